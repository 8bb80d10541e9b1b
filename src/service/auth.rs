//! The admin API's bearer token check.
//!
//! Both sides are hashed with SHA-256 before the comparison, and the digests are compared with
//! `subtle`'s constant-time equality: the time taken then depends on neither the length of the
//! token nor the position of the first wrong byte.
//!
//! Guessing is slowed by [`AuthFailures`]: after [`MAX_FAILURES`] wrong tokens within
//! [`FAILURE_WINDOW`] from one peer (one IP address; all peers together when the server is not
//! told the peer's address), every admin call from it is a 429 with `Retry-After` until the
//! oldest failure leaves the window. The scheme name is matched case-insensitively
//! (RFC 7235 section 2.1).

use std::collections::{HashMap, VecDeque};
use std::net::{IpAddr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::extract::ConnectInfo;

use axum::extract::{Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

use super::{AppError, AppState};

/// The configured admin token, kept only as its digest.
#[derive(Clone)]
pub struct AdminToken([u8; 32]);

impl std::fmt::Debug for AdminToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("AdminToken(..)")
    }
}

impl AdminToken {
    /// Keeps the digest of `token`.
    pub fn new(token: &str) -> Self {
        Self(Sha256::digest(token.as_bytes()).into())
    }

    /// Constant-time check of a presented token.
    pub fn matches(&self, presented: &str) -> bool {
        let digest: [u8; 32] = Sha256::digest(presented.as_bytes()).into();
        self.0.ct_eq(&digest).into()
    }
}

/// Wrong tokens allowed per peer within [`FAILURE_WINDOW`].
pub const MAX_FAILURES: usize = 10;

/// The window wrong tokens are counted in.
pub const FAILURE_WINDOW: Duration = Duration::from_secs(60);

/// Most peers remembered; beyond it the peers with the oldest failures are forgotten, so a
/// flood from many addresses cannot grow the table without bound.
const MAX_PEERS: usize = 4096;

/// Recent wrong admin tokens by peer.
#[derive(Debug, Default)]
pub struct AuthFailures {
    by_peer: Mutex<HashMap<Option<IpAddr>, VecDeque<Instant>>>,
}

impl AuthFailures {
    /// How long `peer` must wait before its next try, if it has used up its failures.
    pub fn blocked_for(&self, peer: Option<IpAddr>, now: Instant) -> Option<Duration> {
        let mut table = self.by_peer.lock().unwrap_or_else(|p| p.into_inner());
        let times = table.get_mut(&peer)?;
        while times
            .front()
            .is_some_and(|t| now.duration_since(*t) >= FAILURE_WINDOW)
        {
            times.pop_front();
        }
        if times.len() < MAX_FAILURES {
            return None;
        }
        times
            .front()
            .map(|oldest| FAILURE_WINDOW.saturating_sub(now.duration_since(*oldest)))
    }

    /// Records a wrong token from `peer`.
    pub fn record(&self, peer: Option<IpAddr>, now: Instant) {
        let mut table = self.by_peer.lock().unwrap_or_else(|p| p.into_inner());
        if table.len() >= MAX_PEERS && !table.contains_key(&peer) {
            table.retain(|_, times| {
                times
                    .back()
                    .is_some_and(|t| now.duration_since(*t) < FAILURE_WINDOW)
            });
            if table.len() >= MAX_PEERS {
                let oldest = table
                    .iter()
                    .min_by_key(|(_, times)| times.back().copied())
                    .map(|(p, _)| *p);
                if let Some(p) = oldest {
                    table.remove(&p);
                }
            }
        }
        let times = table.entry(peer).or_default();
        times.push_back(now);
        if times.len() > MAX_FAILURES {
            times.pop_front();
        }
    }
}

/// The token of an `Authorization: Bearer <token>` header (scheme in any case).
fn bearer_token(value: &str) -> Option<&str> {
    let (scheme, token) = value.trim_start().split_once(' ')?;
    scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
}

/// Middleware on the admin routes: 404 when the admin API is off, 401 without a valid token,
/// 429 after too many wrong ones.
pub async fn require_admin(
    State(state): State<Arc<AppState>>,
    request: Request,
    next: Next,
) -> Response {
    let Some(token) = &state.admin_token else {
        return AppError::AdminDisabled.into_response();
    };
    let peer = request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip());
    let now = Instant::now();
    if let Some(wait) = state.auth_failures.blocked_for(peer, now) {
        return AppError::TooManyAuthFailures {
            retry_after_s: wait.as_secs() + 1,
        }
        .into_response();
    }
    let presented = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(bearer_token);
    match presented {
        None => {
            AppError::Unauthorized("the admin API needs an `Authorization: Bearer <token>` header")
                .into_response()
        }
        Some(p) if !token.matches(p) => {
            tracing::warn!(peer = ?peer, "admin call with a wrong token");
            state.auth_failures.record(peer, now);
            AppError::Unauthorized("the bearer token is not valid").into_response()
        }
        Some(_) => next.run(request).await,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scheme_is_case_insensitive_and_the_token_is_trimmed() {
        for header in ["Bearer abc", "bearer abc", "BEARER  abc ", "bEaReR abc"] {
            assert_eq!(bearer_token(header), Some("abc"), "{header}");
        }
        assert_eq!(bearer_token("Basic abc"), None);
        assert_eq!(bearer_token("Bearerabc"), None);
    }

    #[test]
    fn a_peer_is_blocked_after_its_failures_until_the_window_passes() {
        let failures = AuthFailures::default();
        let (a, b) = (
            Some(IpAddr::from([10, 0, 0, 1])),
            Some(IpAddr::from([10, 0, 0, 2])),
        );
        let t0 = Instant::now();
        for i in 0..MAX_FAILURES {
            assert_eq!(failures.blocked_for(a, t0), None, "after {i}");
            failures.record(a, t0);
        }
        let wait = failures
            .blocked_for(a, t0 + Duration::from_secs(10))
            .unwrap();
        assert_eq!(wait, Duration::from_secs(50));
        assert_eq!(
            failures.blocked_for(b, t0),
            None,
            "another peer is not blocked"
        );
        assert_eq!(failures.blocked_for(a, t0 + FAILURE_WINDOW), None);
    }
}
