//! The documented JSON Schema of [`crate::SceneGraph`] and a validator for the subset of JSON
//! Schema 2020-12 that it uses: `type` (one or a list), `const`, `enum`, `required`,
//! `properties`, `additionalProperties: false`, `items`, `minItems`, `maxItems`, `minimum`,
//! `maximum` and local `$ref` (`#/$defs/<name>`). Any other keyword is reported as unsupported,
//! so the validator cannot silently pass a schema it does not understand.

use serde_json::Value;

/// `schema/scene_graph.schema.json`, embedded.
pub const SCENE_GRAPH_SCHEMA: &str = include_str!("../schema/scene_graph.schema.json");

/// Annotation keywords that do not constrain values.
const ANNOTATIONS: [&str; 5] = ["$schema", "$id", "title", "description", "$defs"];

/// Validates `value` against `schema`; returns every violation as `"<json pointer>: <message>"`.
pub fn validate(value: &Value, schema: &Value) -> Result<(), Vec<String>> {
    let mut errors = Vec::new();
    check(value, schema, schema, "", &mut errors);
    if errors.is_empty() {
        Ok(())
    } else {
        Err(errors)
    }
}

/// Validates a value against the embedded scene-graph schema.
pub fn validate_scene_graph(value: &Value) -> Result<(), Vec<String>> {
    let schema: Value = serde_json::from_str(SCENE_GRAPH_SCHEMA).expect("embedded schema is JSON (tested)");
    validate(value, &schema)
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

fn type_matches(v: &Value, t: &str) -> bool {
    let got = type_name(v);
    got == t || (t == "number" && got == "integer")
}

fn check(v: &Value, s: &Value, root: &Value, at: &str, errors: &mut Vec<String>) {
    let Some(s) = s.as_object() else {
        errors.push(format!("{at}: schema is not an object"));
        return;
    };
    for (key, kw) in s {
        match key.as_str() {
            k if ANNOTATIONS.contains(&k) => {}
            "$ref" => {
                let target = kw
                    .as_str()
                    .and_then(|r| r.strip_prefix("#/$defs/"))
                    .and_then(|name| root.get("$defs").and_then(|d| d.get(name)));
                match target {
                    Some(t) => check(v, t, root, at, errors),
                    None => errors.push(format!("{at}: unresolvable $ref {kw}")),
                }
            }
            "type" => {
                let types: Vec<&str> = match kw {
                    Value::String(t) => vec![t.as_str()],
                    Value::Array(a) => a.iter().filter_map(|t| t.as_str()).collect(),
                    _ => vec![],
                };
                if !types.iter().any(|t| type_matches(v, t)) {
                    errors.push(format!("{at}: expected type {}, got {}", types.join(" or "), type_name(v)));
                }
            }
            "const" => {
                if v != kw {
                    errors.push(format!("{at}: expected {kw}, got {v}"));
                }
            }
            "enum" => {
                if !kw.as_array().is_some_and(|a| a.contains(v)) {
                    errors.push(format!("{at}: {v} is not one of {kw}"));
                }
            }
            "required" => {
                if let Some(o) = v.as_object() {
                    for name in kw.as_array().into_iter().flatten().filter_map(|n| n.as_str()) {
                        if !o.contains_key(name) {
                            errors.push(format!("{at}: missing required property '{name}'"));
                        }
                    }
                }
            }
            "properties" => {
                if let (Some(o), Some(props)) = (v.as_object(), kw.as_object()) {
                    for (name, sub) in props {
                        if let Some(x) = o.get(name) {
                            check(x, sub, root, &format!("{at}/{name}"), errors);
                        }
                    }
                }
            }
            "additionalProperties" => {
                if let Some(o) = v.as_object() {
                    let known = s.get("properties").and_then(|p| p.as_object());
                    match kw {
                        Value::Bool(false) => {
                            for name in o.keys().filter(|n| !known.is_some_and(|k| k.contains_key(*n))) {
                                errors.push(format!("{at}: property '{name}' is not allowed"));
                            }
                        }
                        Value::Bool(true) => {}
                        _ => errors.push(format!("{at}: unsupported additionalProperties {kw}")),
                    }
                }
            }
            "items" => {
                if let Some(a) = v.as_array() {
                    for (i, x) in a.iter().enumerate() {
                        check(x, kw, root, &format!("{at}/{i}"), errors);
                    }
                }
            }
            "minItems" | "maxItems" => {
                if let (Some(a), Some(n)) = (v.as_array(), kw.as_u64()) {
                    let ok = if key == "minItems" { a.len() as u64 >= n } else { a.len() as u64 <= n };
                    if !ok {
                        errors.push(format!("{at}: {} items violates {key} {n}", a.len()));
                    }
                }
            }
            "minimum" | "maximum" => {
                if let (Some(x), Some(b)) = (v.as_f64(), kw.as_f64()) {
                    let ok = if key == "minimum" { x >= b } else { x <= b };
                    if !ok {
                        errors.push(format!("{at}: {x} violates {key} {b}"));
                    }
                }
            }
            other => errors.push(format!("{at}: unsupported schema keyword '{other}'")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn schema_is_draft_2020_12_and_uses_only_supported_keywords() {
        let s: Value = serde_json::from_str(SCENE_GRAPH_SCHEMA).unwrap();
        assert_eq!(s["$schema"], "https://json-schema.org/draft/2020-12/schema");
        // Validating null against each definition reports type errors only, never an
        // unsupported keyword.
        for (name, def) in s["$defs"].as_object().unwrap() {
            if let Err(e) = validate(&Value::Null, &json!({"$defs": s["$defs"], "$ref": format!("#/$defs/{name}")})) {
                assert!(e.iter().all(|m| !m.contains("unsupported")), "{name}: {e:?}");
            }
            let _ = def;
        }
    }

    #[test]
    fn validator_catches_each_kind_of_violation() {
        let schema = json!({
            "type": "object", "required": ["a", "b"], "additionalProperties": false,
            "properties": {
                "a": {"type": "array", "items": {"$ref": "#/$defs/p"}, "minItems": 1, "maxItems": 2},
                "b": {"enum": ["x", "y"]}, "c": {"type": ["string", "null"]}, "d": {"const": 3}
            },
            "$defs": {"p": {"type": "number", "minimum": 0, "maximum": 1}}
        });
        assert!(validate(&json!({"a": [0.5], "b": "x", "c": null, "d": 3}), &schema).is_ok());
        let bad = [
            json!({"a": [0.5]}),
            json!({"a": [1.5], "b": "x"}),
            json!({"a": [-1], "b": "x"}),
            json!({"a": [], "b": "x"}),
            json!({"a": [0, 0, 0], "b": "x"}),
            json!({"a": [0], "b": "z"}),
            json!({"a": [0], "b": "x", "c": 1}),
            json!({"a": [0], "b": "x", "d": 4}),
            json!({"a": [0], "b": "x", "e": 1}),
            json!({"a": ["s"], "b": "x"}),
        ];
        for v in bad {
            assert!(validate(&v, &schema).is_err(), "{v} should fail");
        }
        assert!(validate(&json!(1), &json!({"pattern": "x"})).unwrap_err()[0].contains("unsupported"));
    }
}
