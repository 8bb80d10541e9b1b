//! The one JSON shape of every refusal (RFC 9457 problem details), apart from the mapping of
//! errors to statuses ([`super::error`]), so the HTTP layer's own refusals
//! ([`super::head_errors`]) build it without depending on every route's errors.

use serde::Serialize;

/// Prefix of the `type` URI of the problems this service defines (documented in docs/api.md).
pub const TYPE_PREFIX: &str = "urn:gearbox-diag:problem:";

/// An RFC 9457 problem details object.
#[derive(Debug, Clone, Serialize)]
pub struct Problem {
    /// URI naming the kind of problem (`about:blank` for plain HTTP errors).
    #[serde(rename = "type")]
    pub type_uri: String,
    /// The HTTP reason phrase of the status.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong with this request, and what would be accepted.
    pub detail: String,
    /// The request path this occurrence belongs to.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    /// The request id (also in the `x-request-id` response header), to find the log lines.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub request_id: Option<String>,
}
