//! openapi.yaml as the oracle for every response a test receives.
//!
//! The spec is read once and its OpenAPI 3.0 schema objects are rewritten into JSON Schema
//! draft 4 (the vocabulary OpenAPI 3.0 extends), which the `jsonschema` crate then checks:
//! - `nullable: true` becomes `anyOf: [{type: null}, <the schema>]`, so a `null` passes exactly
//!   where the spec allows it (the one 3.1-style `type: [number, 'null']` is plain JSON Schema);
//! - `$ref`s point at `#/components/...`: each validator's root document carries the spec's
//!   `components`, so they resolve where they are written;
//! - `type: integer` also asks for a number written without a fraction (`x-integer-literal`):
//!   JSON Schema counts `1.0` as an integer, but a client parsing into an integer type does not,
//!   and the server must not send a float where the spec promises an integer;
//! - `format: uuid` is checked (draft 4 knows no `uuid`, so it is registered here).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use axum::http::Method;
use jsonschema::{paths::Location, Draft, Keyword, ValidationError, Validator};
use serde_json::{json, Map, Value};

/// The extension keyword that `to_json_schema` puts beside every `type: integer`.
const INTEGER_LITERAL: &str = "x-integer-literal";

/// openapi.yaml as parsed, untouched.
pub fn spec() -> &'static Value {
    static SPEC: OnceLock<Value> = OnceLock::new();
    SPEC.get_or_init(|| {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"))
            .expect("openapi.yaml is readable");
        serde_yaml::from_str(&text).expect("openapi.yaml parses")
    })
}

/// The spec with every schema object rewritten into JSON Schema (same layout, same pointers).
fn json_schema_spec() -> &'static Value {
    static CONVERTED: OnceLock<Value> = OnceLock::new();
    CONVERTED.get_or_init(|| to_json_schema(spec()))
}

/// OpenAPI 3.0 schema keywords -> JSON Schema draft 4, recursively. Values that are data, not
/// schemas (`example`, `default`, `enum`), are copied as they are.
fn to_json_schema(node: &Value) -> Value {
    match node {
        Value::Object(map) => {
            let mut out = Map::new();
            for (key, value) in map {
                let value = match key.as_str() {
                    "nullable" => continue,
                    "example" | "examples" | "default" | "enum" => value.clone(),
                    _ => to_json_schema(value),
                };
                out.insert(key.clone(), value);
            }
            if out.get("type") == Some(&json!("integer")) {
                out.insert(INTEGER_LITERAL.to_string(), Value::Bool(true));
            }
            let out = Value::Object(out);
            if map.get("nullable") == Some(&Value::Bool(true)) {
                json!({"anyOf": [{"type": "null"}, out]})
            } else {
                out
            }
        }
        Value::Array(items) => Value::Array(items.iter().map(to_json_schema).collect()),
        other => other.clone(),
    }
}

/// `x-integer-literal`: a number must be stored as an integer (`1`, not `1.0`).
struct IntegerLiteral;

impl<'i> Keyword<'i> for IntegerLiteral {
    fn validate(&self, instance: &'i Value) -> Result<(), ValidationError<'i>> {
        if self.is_valid(instance) {
            Ok(())
        } else {
            Err(ValidationError::custom(format!(
                "{instance} is written with a fraction where an integer is promised"
            )))
        }
    }

    fn is_valid(&self, instance: &'i Value) -> bool {
        instance
            .as_number()
            .is_none_or(|n| n.is_i64() || n.is_u64())
    }
}

fn integer_literal<'a>(
    _parent: &'a Map<String, Value>,
    _value: &'a Value,
    _path: Location,
) -> Result<Box<dyn for<'i> Keyword<'i>>, ValidationError<'a>> {
    Ok(Box::new(IntegerLiteral))
}

/// The compiled validator for the schema at `pointer` in the spec (compiled once, then shared).
fn validator(pointer: &str) -> Arc<Validator> {
    static CACHE: OnceLock<Mutex<HashMap<String, Arc<Validator>>>> = OnceLock::new();
    let mut cache = CACHE.get_or_init(Default::default).lock().unwrap();
    if let Some(v) = cache.get(pointer) {
        return v.clone();
    }
    let converted = json_schema_spec();
    let schema = converted
        .pointer(pointer)
        .unwrap_or_else(|| panic!("no schema at {pointer}"));
    // `allOf` rather than merging: draft 4 ignores the siblings of a root `$ref`.
    let root = json!({
        "$schema": "http://json-schema.org/draft-04/schema#",
        "components": converted["components"],
        "allOf": [schema],
    });
    let compiled = jsonschema::options()
        .with_draft(Draft::Draft4)
        .should_validate_formats(true)
        .with_format("uuid", |s| uuid::Uuid::parse_str(s).is_ok())
        .with_keyword(INTEGER_LITERAL, integer_literal)
        .build(&root)
        .unwrap_or_else(|e| panic!("the schema at {pointer} does not compile: {e}"));
    let compiled = Arc::new(compiled);
    cache.insert(pointer.to_string(), compiled.clone());
    compiled
}

/// A JSON pointer token (RFC 6901).
fn token(s: &str) -> String {
    s.replace('~', "~0").replace('/', "~1")
}

/// Where openapi.yaml keeps the body schema of this response, or `None` if it documents the
/// response without a schema. Panics if the route, status or content type is not documented.
fn response_schema_pointer(
    method: &Method,
    template: &str,
    status: u16,
    content_type: &str,
) -> Option<String> {
    let operation = format!(
        "/paths/{}/{}",
        token(template),
        method.as_str().to_ascii_lowercase()
    );
    let Some(op) = spec().pointer(&operation) else {
        panic!("{method} {template} is not in openapi.yaml");
    };
    let mut response_at = format!("{operation}/responses/{status}");
    let Some(mut response) = op.pointer(&format!("/responses/{status}")) else {
        panic!("{method} {template}: status {status} is not documented");
    };
    if let Some(r) = response.get("$ref").and_then(Value::as_str) {
        response_at = r.strip_prefix('#').expect("a local $ref").to_string();
        response = spec()
            .pointer(&response_at)
            .unwrap_or_else(|| panic!("dangling $ref {r}"));
    }
    let essence = content_type.split(';').next().unwrap_or("").trim();
    let media = format!("/content/{}", token(essence));
    let Some(media_type) = response.pointer(&media) else {
        panic!("{method} {template} {status}: content type {essence} is not documented");
    };
    media_type
        .get("schema")
        .map(|_| format!("{response_at}{media}/schema"))
}

/// Every way `body` breaks the schema openapi.yaml documents for this response (empty if it
/// fits). Panics if openapi.yaml does not document the response at all.
pub fn response_errors(
    method: &Method,
    template: &str,
    status: u16,
    content_type: &str,
    body: &Value,
) -> Vec<String> {
    let Some(pointer) = response_schema_pointer(method, template, status, content_type) else {
        return Vec::new();
    };
    validator(&pointer)
        .iter_errors(body)
        .map(|e| format!("{}: {e}", e.instance_path()))
        .collect()
}

/// Panics unless openapi.yaml documents this response and its body fits the schema.
pub fn check_response(
    method: &Method,
    template: &str,
    status: u16,
    content_type: &str,
    body: &Value,
) {
    let errors = response_errors(method, template, status, content_type, body);
    assert!(
        errors.is_empty(),
        "{method} {template} {status}: the body does not fit openapi.yaml:\n  {}\nbody: {body}",
        errors.join("\n  ")
    );
}
