//! The JSON Schemas of the report (`verify/schema/report.schema.json`) and of a
//! diagnostic (`verify/schema/diagnostic.schema.json`), and a validator
//! of the subset of JSON Schema 2020-12 it uses. Any other keyword is an error, so
//! the schema cannot silently ask for more than is checked.

use serde_json::Value;

/// The schema file, as committed.
pub const REPORT_SCHEMA: &str = include_str!("../schema/report.schema.json");

/// The schema of one diagnostic of `formation --message-format json`.
pub const DIAGNOSTIC_SCHEMA: &str = include_str!("../schema/diagnostic.schema.json");

/// Keywords that only annotate.
const ANNOTATIONS: [&str; 7] = ["$schema", "$id", "title", "description", "$comment", "examples", "default"];

/// Validates `instance` against `schema` (whose `$ref`s point into `schema` itself).
/// Returns every violation as `path: message`; empty when valid.
pub fn validate(schema: &Value, instance: &Value) -> Vec<String> {
    let mut errors = Vec::new();
    check(schema, schema, instance, "$", &mut errors);
    errors
}

/// Validates a report's JSON against [`REPORT_SCHEMA`].
pub fn validate_report(instance: &Value) -> Vec<String> {
    match serde_json::from_str::<Value>(REPORT_SCHEMA) {
        Ok(schema) => validate(&schema, instance),
        Err(e) => vec![format!("the schema file is not JSON: {e}")],
    }
}

/// Validates one diagnostic object against [`DIAGNOSTIC_SCHEMA`].
pub fn validate_diagnostic(instance: &Value) -> Vec<String> {
    match serde_json::from_str::<Value>(DIAGNOSTIC_SCHEMA) {
        Ok(schema) => validate(&schema, instance),
        Err(e) => vec![format!("the schema file is not JSON: {e}")],
    }
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(n) if n.is_i64() || n.is_u64() => "integer",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "array",
        Value::Object(_) => "object",
    }
}

fn has_type(v: &Value, t: &str) -> bool {
    let actual = type_name(v);
    actual == t || (t == "number" && actual == "integer")
}

fn resolve<'a>(root: &'a Value, reference: &str) -> Option<&'a Value> {
    let pointer = reference.strip_prefix('#')?;
    root.pointer(pointer)
}

fn check(root: &Value, schema: &Value, v: &Value, path: &str, errors: &mut Vec<String>) {
    let Some(obj) = schema.as_object() else {
        if schema != &Value::Bool(true) {
            errors.push(format!("{path}: schema is not an object"));
        }
        return;
    };
    for (key, s) in obj {
        match key.as_str() {
            k if ANNOTATIONS.contains(&k) => {}
            "$defs" | "then" => {}
            "$ref" => match s.as_str().and_then(|r| resolve(root, r)) {
                Some(target) => check(root, target, v, path, errors),
                None => errors.push(format!("{path}: unresolvable $ref {s}")),
            },
            "type" => {
                let ok = match s {
                    Value::String(t) => has_type(v, t),
                    Value::Array(ts) => ts.iter().filter_map(Value::as_str).any(|t| has_type(v, t)),
                    _ => false,
                };
                if !ok {
                    errors.push(format!("{path}: expected type {s}, got {}", type_name(v)));
                }
            }
            "const" => {
                if v != s {
                    errors.push(format!("{path}: expected {s}, got {v}"));
                }
            }
            "enum" => {
                if !s.as_array().is_some_and(|a| a.contains(v)) {
                    errors.push(format!("{path}: {v} is not one of {s}"));
                }
            }
            "required" => {
                if let (Some(req), Some(o)) = (s.as_array(), v.as_object()) {
                    for r in req.iter().filter_map(Value::as_str) {
                        if !o.contains_key(r) {
                            errors.push(format!("{path}: missing required key `{r}`"));
                        }
                    }
                }
            }
            "properties" => {
                if let (Some(props), Some(o)) = (s.as_object(), v.as_object()) {
                    for (k, sub) in props {
                        if let Some(x) = o.get(k) {
                            check(root, sub, x, &format!("{path}.{k}"), errors);
                        }
                    }
                }
            }
            "additionalProperties" => {
                if let Some(o) = v.as_object() {
                    let props = obj.get("properties").and_then(Value::as_object);
                    for (k, x) in o {
                        if props.is_some_and(|p| p.contains_key(k)) {
                            continue;
                        }
                        match s {
                            Value::Bool(false) => errors.push(format!("{path}: unexpected key `{k}`")),
                            Value::Bool(true) => {}
                            sub => check(root, sub, x, &format!("{path}.{k}"), errors),
                        }
                    }
                }
            }
            "items" => {
                if let Some(a) = v.as_array() {
                    for (i, x) in a.iter().enumerate() {
                        check(root, s, x, &format!("{path}[{i}]"), errors);
                    }
                }
            }
            "minItems" | "maxItems" => {
                if let (Some(n), Some(a)) = (s.as_u64(), v.as_array()) {
                    let len = a.len() as u64;
                    if (key == "minItems" && len < n) || (key == "maxItems" && len > n) {
                        errors.push(format!("{path}: {len} items violates {key} = {n}"));
                    }
                }
            }
            "minLength" => {
                if let (Some(n), Some(text)) = (s.as_u64(), v.as_str()) {
                    if (text.chars().count() as u64) < n {
                        errors.push(format!("{path}: shorter than {n}"));
                    }
                }
            }
            "minimum" => {
                if let (Some(m), Some(x)) = (s.as_f64(), v.as_f64()) {
                    if x < m {
                        errors.push(format!("{path}: {x} < minimum {m}"));
                    }
                }
            }
            "allOf" => {
                for sub in s.as_array().into_iter().flatten() {
                    check(root, sub, v, path, errors);
                }
            }
            "if" => {
                let mut probe = Vec::new();
                check(root, s, v, path, &mut probe);
                if probe.is_empty() {
                    if let Some(then) = obj.get("then") {
                        check(root, then, v, path, errors);
                    }
                }
            }
            other => errors.push(format!("{path}: unsupported schema keyword `{other}`")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_schema_file_uses_only_supported_keywords() {
        let schema: Value = serde_json::from_str(REPORT_SCHEMA).unwrap();
        // Validating the empty object reaches every top-level keyword; missing keys are
        // the only expected complaints.
        let errs = validate(&schema, &json!({}));
        assert!(errs.iter().all(|e| e.contains("missing required key")), "{errs:?}");
    }

    #[test]
    fn catches_each_kind_of_violation() {
        let schema = json!({
            "type": "object", "additionalProperties": false, "required": ["a", "b"],
            "properties": {
                "a": { "enum": ["x", "y"] },
                "b": { "type": "array", "items": { "$ref": "#/$defs/n" }, "maxItems": 2 }
            },
            "$defs": { "n": { "type": "number", "minimum": 0 } },
            "allOf": [{ "if": { "properties": { "a": { "const": "y" } } }, "then": { "required": ["c"] } }]
        });
        assert!(validate(&schema, &json!({ "a": "x", "b": [1, 2.5] })).is_empty());
        let bad = json!({ "a": "y", "b": [-1, 2, 3], "z": 1 });
        let errs = validate(&schema, &bad);
        for needle in ["unexpected key `z`", "minimum", "maxItems", "missing required key `c`"] {
            assert!(errs.iter().any(|e| e.contains(needle)), "{needle} not in {errs:?}");
        }
        assert!(!validate(&schema, &json!({ "a": "w", "b": [] })).is_empty());
        assert!(!validate(&json!({ "pattern": "x" }), &json!("x")).is_empty());
    }
}
