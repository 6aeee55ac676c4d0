//! A JSON Schema (draft-07) validator for the keywords formlog's schemas use, so the tests
//! can check messages against schemas without the `jsonschema` crate (whose dependency
//! tree changed features of crates the release build shares: see docs/ARCHITECTURE.md,
//! "Dependencies").
//!
//! It knows `type`, `enum`, `minimum`, `maximum`, `required`, `properties`,
//! `additionalProperties`, `items` (one schema or a tuple), `minItems`, `maxItems`, `allOf`,
//! `anyOf`, `oneOf` and local `$ref`s (`#/definitions/…`); `format` (schemars' `uint64`,
//! `double`, … — no draft-07 format, so annotations only, as for any validator),
//! `description`, `title`, `default`, `$schema` and `definitions` are annotations or
//! containers. Any other keyword makes [`Validator::new`] refuse the schema, so a schema
//! that grows a keyword this file does not check fails loudly instead of passing unchecked.

use serde_json::{Map, Value};

/// A schema checked once for keywords this validator knows.
pub struct Validator {
    root: Value,
}

const ANNOTATIONS: [&str; 6] = ["description", "title", "default", "$schema", "definitions", "format"];
const CHECKED: [&str; 14] = [
    "type",
    "enum",
    "minimum",
    "maximum",
    "required",
    "properties",
    "additionalProperties",
    "items",
    "minItems",
    "maxItems",
    "allOf",
    "anyOf",
    "oneOf",
    "$ref",
];
const TYPES: [&str; 7] = ["null", "boolean", "object", "array", "number", "integer", "string"];

impl Validator {
    /// The validator of `schema`, or why it is no schema this validator can check.
    pub fn new(schema: &Value) -> Result<Validator, String> {
        check_schema(schema, schema, "#")?;
        Ok(Validator { root: schema.clone() })
    }

    /// Every way `instance` breaks the schema, one line each ("" when it validates).
    pub fn iter_errors(&self, instance: &Value) -> std::vec::IntoIter<String> {
        let mut errors = Vec::new();
        validate(&self.root, &self.root, instance, "", &mut errors);
        errors.into_iter()
    }
}

fn resolve<'a>(root: &'a Value, reference: &str) -> Result<&'a Value, String> {
    let pointer = reference.strip_prefix('#').ok_or_else(|| format!("{reference}: not a local $ref"))?;
    root.pointer(pointer).ok_or_else(|| format!("{reference}: nothing there"))
}

fn subschemas<'a>(s: &'a Map<String, Value>, key: &str, at: &str) -> Result<&'a [Value], String> {
    match s.get(key) {
        None => Ok(&[]),
        Some(Value::Array(a)) if !a.is_empty() => Ok(a),
        Some(v) => Err(format!("{at}/{key}: {v} is not a non-empty array of schemas")),
    }
}

/// Refuses keywords this validator does not check and malformed values of those it does.
fn check_schema(root: &Value, schema: &Value, at: &str) -> Result<(), String> {
    let s = match schema {
        Value::Bool(_) => return Ok(()),
        Value::Object(s) => s,
        other => return Err(format!("{at}: {other} is not a schema")),
    };
    for key in s.keys() {
        if !ANNOTATIONS.contains(&key.as_str()) && !CHECKED.contains(&key.as_str()) {
            return Err(format!("{at}: keyword {key:?} is not checked by tests/common/schema.rs"));
        }
    }
    if let Some(t) = s.get("type") {
        let names: Vec<&Value> = match t {
            Value::Array(a) => a.iter().collect(),
            one => vec![one],
        };
        if names.is_empty() || !names.iter().all(|n| n.as_str().is_some_and(|n| TYPES.contains(&n))) {
            return Err(format!("{at}/type: {t} names no JSON type"));
        }
    }
    if s.get("enum").is_some_and(|e| !e.is_array()) {
        return Err(format!("{at}/enum: not an array"));
    }
    for key in ["minimum", "maximum"] {
        if s.get(key).is_some_and(|m| !m.is_number()) {
            return Err(format!("{at}/{key}: not a number"));
        }
    }
    for key in ["minItems", "maxItems"] {
        if s.get(key).is_some_and(|m| !m.is_u64()) {
            return Err(format!("{at}/{key}: not a count"));
        }
    }
    if let Some(r) = s.get("required") {
        if !r.as_array().is_some_and(|r| r.iter().all(Value::is_string)) {
            return Err(format!("{at}/required: not an array of names"));
        }
    }
    if let Some(p) = s.get("properties") {
        let p = p.as_object().ok_or_else(|| format!("{at}/properties: not an object"))?;
        for (name, sub) in p {
            check_schema(root, sub, &format!("{at}/properties/{name}"))?;
        }
    }
    if let Some(d) = s.get("definitions") {
        let d = d.as_object().ok_or_else(|| format!("{at}/definitions: not an object"))?;
        for (name, sub) in d {
            check_schema(root, sub, &format!("{at}/definitions/{name}"))?;
        }
    }
    if let Some(a) = s.get("additionalProperties") {
        check_schema(root, a, &format!("{at}/additionalProperties"))?;
    }
    match s.get("items") {
        Some(Value::Array(tuple)) => {
            for (i, sub) in tuple.iter().enumerate() {
                check_schema(root, sub, &format!("{at}/items/{i}"))?;
            }
        }
        Some(one) => check_schema(root, one, &format!("{at}/items"))?,
        None => {}
    }
    for key in ["allOf", "anyOf", "oneOf"] {
        for (i, sub) in subschemas(s, key, at)?.iter().enumerate() {
            check_schema(root, sub, &format!("{at}/{key}/{i}"))?;
        }
    }
    if let Some(r) = s.get("$ref") {
        let r = r.as_str().ok_or_else(|| format!("{at}/$ref: not a string"))?;
        resolve(root, r).map_err(|e| format!("{at}/$ref: {e}"))?;
    }
    Ok(())
}

fn is_type(v: &Value, name: &str) -> bool {
    match name {
        "null" => v.is_null(),
        "boolean" => v.is_boolean(),
        "object" => v.is_object(),
        "array" => v.is_array(),
        "number" => v.is_number(),
        // Draft 07: any number with a zero fractional part is an integer.
        "integer" => v.is_i64() || v.is_u64() || v.as_f64().is_some_and(|f| f.fract() == 0.0),
        "string" => v.is_string(),
        _ => unreachable!("checked by check_schema"),
    }
}

/// JSON equality with numbers compared by value (1 equals 1.0), as `enum` asks.
fn equal(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => match (x.as_i64(), y.as_i64(), x.as_u64(), y.as_u64()) {
            (Some(x), Some(y), _, _) => x == y,
            (_, _, Some(x), Some(y)) => x == y,
            _ => x.as_f64() == y.as_f64(),
        },
        (Value::Array(x), Value::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(x, y)| equal(x, y)),
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| equal(v, w)))
        }
        _ => a == b,
    }
}

/// `v` compared with the bound `m` (`v - m` in sign), exact for integers.
fn compare(v: &serde_json::Number, m: &serde_json::Number) -> std::cmp::Ordering {
    let int = |n: &serde_json::Number| n.as_i64().map(i128::from).or(n.as_u64().map(i128::from));
    match (int(v), int(m)) {
        (Some(v), Some(m)) => v.cmp(&m),
        _ => v.as_f64().unwrap().partial_cmp(&m.as_f64().unwrap()).unwrap_or(std::cmp::Ordering::Less),
    }
}

fn validate(root: &Value, schema: &Value, v: &Value, path: &str, errors: &mut Vec<String>) {
    let s = match schema {
        Value::Bool(true) => return,
        Value::Bool(false) => return errors.push(format!("{v} is not allowed at {path:?}")),
        Value::Object(s) => s,
        _ => unreachable!("checked by check_schema"),
    };
    if let Some(Value::String(r)) = s.get("$ref") {
        // Draft 07: a `$ref` stands for the whole schema; keywords beside it are ignored.
        return validate(root, resolve(root, r).expect("checked by check_schema"), v, path, errors);
    }
    let at = |path: &str| if path.is_empty() { String::new() } else { format!(" at {path:?}") };
    if let Some(t) = s.get("type") {
        let names: Vec<&str> = match t {
            Value::Array(a) => a.iter().filter_map(Value::as_str).collect(),
            one => vec![one.as_str().unwrap()],
        };
        if !names.iter().any(|n| is_type(v, n)) {
            let wanted = if names.len() == 1 { format!("{:?}", names[0]) } else { format!("{names:?}") };
            errors.push(format!("{v} is not of type {wanted}{}", at(path)));
        }
    }
    if let Some(Value::Array(options)) = s.get("enum") {
        if !options.iter().any(|o| equal(o, v)) {
            errors.push(format!("{v} is not one of {}{}", Value::Array(options.clone()), at(path)));
        }
    }
    if let Value::Number(n) = v {
        if let Some(Value::Number(m)) = s.get("minimum") {
            if compare(n, m).is_lt() {
                errors.push(format!("{v} is less than the minimum of {m}{}", at(path)));
            }
        }
        if let Some(Value::Number(m)) = s.get("maximum") {
            if compare(n, m).is_gt() {
                errors.push(format!("{v} is greater than the maximum of {m}{}", at(path)));
            }
        }
    }
    if let Value::Object(o) = v {
        for name in s.get("required").and_then(Value::as_array).into_iter().flatten() {
            let name = name.as_str().unwrap();
            if !o.contains_key(name) {
                errors.push(format!("{name:?} is a required property{}", at(path)));
            }
        }
        let properties = s.get("properties").and_then(Value::as_object);
        for (name, value) in o {
            let inner = format!("{path}/{name}");
            match properties.and_then(|p| p.get(name)) {
                Some(sub) => validate(root, sub, value, &inner, errors),
                None => match s.get("additionalProperties") {
                    Some(Value::Bool(false)) => {
                        errors.push(format!("additional property {name:?} is not allowed{}", at(path)))
                    }
                    Some(extra) => validate(root, extra, value, &inner, errors),
                    None => {}
                },
            }
        }
    }
    if let Value::Array(a) = v {
        match s.get("items") {
            Some(Value::Array(tuple)) => {
                for (i, (sub, item)) in tuple.iter().zip(a).enumerate() {
                    validate(root, sub, item, &format!("{path}/{i}"), errors);
                }
            }
            Some(one) => {
                for (i, item) in a.iter().enumerate() {
                    validate(root, one, item, &format!("{path}/{i}"), errors);
                }
            }
            None => {}
        }
        if let Some(n) = s.get("minItems").and_then(Value::as_u64) {
            if (a.len() as u64) < n {
                errors.push(format!("{v} has fewer than {n} items{}", at(path)));
            }
        }
        if let Some(n) = s.get("maxItems").and_then(Value::as_u64) {
            if a.len() as u64 > n {
                errors.push(format!("{v} has more than {n} items{}", at(path)));
            }
        }
    }
    for sub in s.get("allOf").and_then(Value::as_array).into_iter().flatten() {
        validate(root, sub, v, path, errors);
    }
    let passes = |sub: &Value| {
        let mut e = Vec::new();
        validate(root, sub, v, path, &mut e);
        e.is_empty()
    };
    if let Some(Value::Array(options)) = s.get("anyOf") {
        if !options.iter().any(passes) {
            errors.push(format!("{v} is not valid under any of the schemas listed in 'anyOf'{}", at(path)));
        }
    }
    if let Some(Value::Array(options)) = s.get("oneOf") {
        match options.iter().filter(|o| passes(o)).count() {
            1 => {}
            0 => errors
                .push(format!("{v} is not valid under any of the schemas listed in 'oneOf'{}", at(path))),
            _ => errors.push(format!(
                "{v} is valid under more than one of the schemas listed in 'oneOf'{}",
                at(path)
            )),
        }
    }
}
