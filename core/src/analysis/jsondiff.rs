//! Field-by-field comparison of JSON messages, shared by replay (exact) and diff (with
//! tolerances). Paths are dotted: `state.x`, `covariance.3`.

use serde_json::Value;

/// When two numbers count as equal: |a − b| ≤ abs or ≤ rel·max(|a|, |b|). Zero: exact.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tolerance {
    /// Absolute tolerance.
    pub abs: f64,
    /// Relative tolerance.
    pub rel: f64,
}

impl Tolerance {
    /// Bit-for-bit equality of the decoded values.
    pub const EXACT: Tolerance = Tolerance { abs: 0.0, rel: 0.0 };

    /// True when the numbers are equal under this tolerance.
    pub fn equal(&self, a: f64, b: f64) -> bool {
        a == b || (a - b).abs() <= self.abs || (a - b).abs() <= self.rel * a.abs().max(b.abs())
    }
}

/// Where two messages differ first.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldDifference {
    /// Dotted path of the field ("" for the whole value).
    pub path: String,
    /// The value in the first message (null when absent).
    pub a: Value,
    /// The value in the second message (null when absent).
    pub b: Value,
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// True when `path` is ignored: equal to an ignored field or inside one.
fn ignored(path: &str, ignore: &[String]) -> bool {
    ignore
        .iter()
        .any(|i| path == i || path.strip_prefix(i.as_str()).is_some_and(|rest| rest.starts_with('.')))
}

/// The first field (in key order) where `a` and `b` differ, skipping ignored fields.
pub fn first_difference(a: &Value, b: &Value, tol: Tolerance, ignore: &[String]) -> Option<FieldDifference> {
    walk(a, b, "", tol, ignore)
}

fn walk(a: &Value, b: &Value, path: &str, tol: Tolerance, ignore: &[String]) -> Option<FieldDifference> {
    if !path.is_empty() && ignored(path, ignore) {
        return None;
    }
    let differ = || Some(FieldDifference { path: path.to_string(), a: a.clone(), b: b.clone() });
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                walk(
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    &join(path, k),
                    tol,
                    ignore,
                )
            })
        }
        (Value::Array(x), Value::Array(y)) => {
            let n = x.len().max(y.len());
            (0..n).find_map(|i| {
                walk(
                    x.get(i).unwrap_or(&Value::Null),
                    y.get(i).unwrap_or(&Value::Null),
                    &join(path, &i.to_string()),
                    tol,
                    ignore,
                )
            })
        }
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            _ if x == y => None,
            // Integers (ns timestamps, ids) compare exactly: beyond 2^53 an f64 would blur them.
            _ if (x.is_u64() || x.is_i64()) && (y.is_u64() || y.is_i64()) && tol == Tolerance::EXACT => {
                differ()
            }
            (Some(p), Some(q)) if tol.equal(p, q) => None,
            _ => differ(),
        },
        _ if a == b => None,
        _ => differ(),
    }
}

/// Calls `f(path, a, b)` for every numeric field present in both values (not ignored).
pub fn numeric_pairs(a: &Value, b: &Value, ignore: &[String], f: &mut dyn FnMut(&str, f64, f64)) {
    pairs(a, b, "", ignore, f)
}

fn pairs(a: &Value, b: &Value, path: &str, ignore: &[String], f: &mut dyn FnMut(&str, f64, f64)) {
    if !path.is_empty() && ignored(path, ignore) {
        return;
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                if let Some(vb) = y.get(k) {
                    pairs(va, vb, &join(path, k), ignore, f);
                }
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                pairs(va, vb, &join(path, &i.to_string()), ignore, f);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            if let (Some(p), Some(q)) = (x.as_f64(), y.as_f64()) {
                f(path, p, q);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn finds_the_first_differing_field() {
        let a = json!({"robot_id": 1, "pose": {"x": 1.0, "y": 2.0}, "ids": [1, 2]});
        let b = json!({"robot_id": 1, "pose": {"x": 1.0, "y": 2.05}, "ids": [1, 3]});
        let d = first_difference(&a, &b, Tolerance::EXACT, &[]).unwrap();
        assert_eq!(d.path, "ids.1");
        let d = first_difference(&a, &b, Tolerance::EXACT, &["ids".into()]).unwrap();
        assert_eq!((d.path.as_str(), d.a, d.b), ("pose.y", json!(2.0), json!(2.05)));
        assert!(first_difference(&a, &b, Tolerance { abs: 0.1, rel: 0.0 }, &["ids".into()]).is_none());
        // Ignoring `pose` ignores pose.y, but not a field that merely starts with the name.
        let c = json!({"pose": 1, "poses": 2});
        let e = json!({"pose": 3, "poses": 4});
        assert_eq!(first_difference(&c, &e, Tolerance::EXACT, &["pose".into()]).unwrap().path, "poses");
    }

    #[test]
    fn large_integers_compare_exactly() {
        let a = json!({"t_ns": 1_765_000_000_000_000_001u64});
        let b = json!({"t_ns": 1_765_000_000_000_000_100u64});
        assert_eq!(first_difference(&a, &b, Tolerance::EXACT, &[]).unwrap().path, "t_ns");
    }

    #[test]
    fn tolerances_by_hand() {
        let t = Tolerance { abs: 0.0, rel: 0.01 };
        assert!(t.equal(100.0, 100.9));
        assert!(!t.equal(100.0, 101.5));
        assert!(Tolerance::EXACT.equal(0.1 + 0.2, 0.1 + 0.2));
        assert!(!Tolerance::EXACT.equal(0.1 + 0.2, 0.3));
        assert!(
            first_difference(&json!({"a": 1}), &json!({"a": 1, "b": null}), Tolerance::EXACT, &[]).is_none()
        );
        assert!(first_difference(&json!({"a": 1}), &json!({"a": 1, "b": 2}), Tolerance::EXACT, &[]).is_some());
    }

    #[test]
    fn numeric_pairs_visits_shared_numbers() {
        let mut seen = Vec::new();
        numeric_pairs(
            &json!({"x": 1.0, "s": "a", "v": [2, 3]}),
            &json!({"x": 1.5, "v": [2, 4]}),
            &[],
            &mut |p, a, b| seen.push((p.to_string(), a, b)),
        );
        assert_eq!(seen, vec![("v.0".into(), 2.0, 2.0), ("v.1".into(), 3.0, 4.0), ("x".into(), 1.0, 1.5)]);
    }
}
