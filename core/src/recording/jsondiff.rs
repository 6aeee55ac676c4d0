//! Field-by-field comparison of JSON messages, shared by replay (exact, plain numbers) and
//! diff (tolerances, and angles compared as angles). Paths are dotted: `state.x`,
//! `covariance.3`.
//!
//! Which fields are angles comes from the log contract (schemas/src/lib.rs): a field named
//! `theta` is a heading in radians (`Pose2D`, `ReferenceState`: poses, UKF means, command
//! states, references, measurement copies), and a field named `orientation` holding
//! `{x, y, z, w}` is a unit quaternion (`foxglove.Pose` in `foxglove.PosesInFrame`). No other
//! field of the contract is an angle (ω and covariances are not).

use serde_json::{Map, Value};
use std::f64::consts::TAU;

/// When two numbers count as equal: |a − b| ≤ abs or ≤ rel·max(|a|, |b|). Zero: exact.
/// For angles, |a − b| is the wrapped difference; for orientations, the rotation angle
/// between them (and max(|a|, |b|) is 1 for unit quaternions).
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
        a == b || self.accepts(Delta::between(a, b))
    }

    /// True when a difference of this size is within the tolerance.
    pub fn accepts(&self, d: Delta) -> bool {
        d.abs <= self.abs || d.abs <= self.rel * d.magnitude
    }
}

/// The size of a difference between two values of one field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delta {
    /// |a − b| (wrapped for an angle, the rotation angle for an orientation).
    pub abs: f64,
    /// max(|a|, |b|): what a relative tolerance is taken of.
    pub magnitude: f64,
}

impl Delta {
    /// Between two plain numbers.
    pub fn between(a: f64, b: f64) -> Self {
        Delta { abs: (a - b).abs(), magnitude: a.abs().max(b.abs()) }
    }

    /// Between two angles in radians: the difference wrapped to [−π, π], so θ and θ + 2π
    /// do not differ and π − ε against −π + ε differs by 2ε.
    pub fn between_angles(a: f64, b: f64) -> Self {
        // IEEE remainder is exact: the only rounding is that of a − b.
        Delta { abs: libm::remainder(a - b, TAU).abs(), magnitude: a.abs().max(b.abs()) }
    }

    /// Between two quaternions (x, y, z, w): the angle of the rotation taking one to the
    /// other, 4·atan2(|p − s·q|, |p + s·q|) with s the sign of p·q, so q and −q (the same
    /// orientation) do not differ. For unit quaternions this equals 2·acos(|p·q|), but
    /// stays accurate for tiny angles, where acos of a number near 1 would round them to 0.
    pub fn between_orientations(p: [f64; 4], q: [f64; 4]) -> Self {
        let dot: f64 = p.iter().zip(&q).map(|(a, b)| a * b).sum();
        let s = if dot < 0.0 { -1.0 } else { 1.0 };
        let norm = |f: &dyn Fn(f64, f64) -> f64| {
            libm::sqrt(p.iter().zip(&q).map(|(a, b)| f(*a, *b) * f(*a, *b)).sum::<f64>())
        };
        let apart = norm(&|a, b| a - s * b);
        let together = norm(&|a, b| a + s * b);
        let magnitude = norm(&|a, _| a).max(norm(&|_, b| b));
        Delta { abs: 4.0 * libm::atan2(apart, together), magnitude }
    }

    /// abs / magnitude (0 when both are 0).
    pub fn relative(&self) -> f64 {
        if self.abs == 0.0 {
            0.0
        } else {
            self.abs / self.magnitude
        }
    }
}

/// How two messages are compared.
#[derive(Debug, Clone, Copy, Default)]
pub struct Comparison<'a> {
    /// When numbers count as equal.
    pub tolerance: Tolerance,
    /// Field paths to skip (a path skips everything inside it too).
    pub ignore: &'a [String],
    /// Compare angles and orientations as angles (see the module doc); otherwise every
    /// number is a plain number, as replay needs for its bit-for-bit check.
    pub angles: bool,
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

/// The last segment of a dotted path.
fn leaf(path: &str) -> &str {
    path.rsplit('.').next().unwrap_or(path)
}

/// True when `path` is ignored: equal to an ignored field or inside one.
fn ignored(path: &str, ignore: &[String]) -> bool {
    ignore
        .iter()
        .any(|i| path == i || path.strip_prefix(i.as_str()).is_some_and(|rest| rest.starts_with('.')))
}

/// True when a field inside `path` (not `path` itself) is ignored.
fn part_ignored(path: &str, ignore: &[String]) -> bool {
    ignore.iter().any(|i| i.strip_prefix(path).is_some_and(|rest| rest.starts_with('.')))
}

/// `{x, y, z, w}`, all numbers and nothing else, as (x, y, z, w).
fn quaternion(m: &Map<String, Value>) -> Option<[f64; 4]> {
    if m.len() != 4 {
        return None;
    }
    let c = |k: &str| m.get(k).and_then(Value::as_f64);
    Some([c("x")?, c("y")?, c("z")?, c("w")?])
}

/// Both sides as orientations, when `path` is an orientation compared as a whole.
fn orientations(a: &Value, b: &Value, path: &str, cmp: &Comparison) -> Option<([f64; 4], [f64; 4])> {
    if !cmp.angles || leaf(path) != "orientation" || part_ignored(path, cmp.ignore) {
        return None;
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => Some((quaternion(x)?, quaternion(y)?)),
        _ => None,
    }
}

/// The first field (in key order) where `a` and `b` differ, skipping ignored fields; every
/// number plain (no angles).
pub fn first_difference(a: &Value, b: &Value, tol: Tolerance, ignore: &[String]) -> Option<FieldDifference> {
    first_difference_with(a, b, &Comparison { tolerance: tol, ignore, angles: false })
}

/// The first field (in key order) where `a` and `b` differ under `cmp`.
pub fn first_difference_with(a: &Value, b: &Value, cmp: &Comparison) -> Option<FieldDifference> {
    walk(a, b, "", cmp)
}

fn walk(a: &Value, b: &Value, path: &str, cmp: &Comparison) -> Option<FieldDifference> {
    if !path.is_empty() && ignored(path, cmp.ignore) {
        return None;
    }
    let differ = || Some(FieldDifference { path: path.to_string(), a: a.clone(), b: b.clone() });
    let tol = cmp.tolerance;
    if let Some((p, q)) = orientations(a, b, path, cmp) {
        return if p == q || tol.accepts(Delta::between_orientations(p, q)) { None } else { differ() };
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                walk(x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null), &join(path, k), cmp)
            })
        }
        (Value::Array(x), Value::Array(y)) => {
            let n = x.len().max(y.len());
            (0..n).find_map(|i| {
                walk(
                    x.get(i).unwrap_or(&Value::Null),
                    y.get(i).unwrap_or(&Value::Null),
                    &join(path, &i.to_string()),
                    cmp,
                )
            })
        }
        (Value::Number(x), Value::Number(y)) => match (x.as_f64(), y.as_f64()) {
            _ if x == y => None,
            (Some(p), Some(q)) if cmp.angles && leaf(path) == "theta" => {
                if tol.accepts(Delta::between_angles(p, q)) {
                    None
                } else {
                    differ()
                }
            }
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

/// Calls `f(path, delta)` for every numeric field present in both values (not ignored) and,
/// when `cmp.angles`, once for every orientation instead of its four components.
pub fn field_deltas(a: &Value, b: &Value, cmp: &Comparison, f: &mut dyn FnMut(&str, Delta)) {
    deltas(a, b, "", cmp, f)
}

fn deltas(a: &Value, b: &Value, path: &str, cmp: &Comparison, f: &mut dyn FnMut(&str, Delta)) {
    if !path.is_empty() && ignored(path, cmp.ignore) {
        return;
    }
    if let Some((p, q)) = orientations(a, b, path, cmp) {
        return f(path, Delta::between_orientations(p, q));
    }
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                if let Some(vb) = y.get(k) {
                    deltas(va, vb, &join(path, k), cmp, f);
                }
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            for (i, (va, vb)) in x.iter().zip(y).enumerate() {
                deltas(va, vb, &join(path, &i.to_string()), cmp, f);
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            if let (Some(p), Some(q)) = (x.as_f64(), y.as_f64()) {
                let angle = cmp.angles && leaf(path) == "theta";
                f(path, if angle { Delta::between_angles(p, q) } else { Delta::between(p, q) });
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
    fn field_deltas_visits_shared_numbers() {
        let mut seen = Vec::new();
        field_deltas(
            &json!({"x": 1.0, "s": "a", "v": [2, 3]}),
            &json!({"x": 1.5, "v": [2, -4]}),
            &Comparison::default(),
            &mut |p, d| seen.push((p.to_string(), d.abs, d.magnitude)),
        );
        assert_eq!(seen, vec![("v.0".into(), 0.0, 2.0), ("v.1".into(), 7.0, 4.0), ("x".into(), 0.5, 1.5)]);
    }

    const EPS: f64 = 1e-3;
    const ANGLES: Comparison = Comparison { tolerance: Tolerance::EXACT, ignore: &[], angles: true };

    fn with_tol(abs: f64) -> Comparison<'static> {
        Comparison { tolerance: Tolerance { abs, rel: 0.0 }, ..ANGLES }
    }

    #[test]
    fn headings_either_side_of_pi_differ_by_twice_epsilon() {
        use std::f64::consts::PI;
        let d = Delta::between_angles(PI - EPS, -PI + EPS);
        assert!((d.abs - 2.0 * EPS).abs() < 1e-12, "{}", d.abs);
        let a = json!({"pose": {"theta": PI - EPS}});
        let b = json!({"pose": {"theta": -PI + EPS}});
        assert!(first_difference_with(&a, &b, &with_tol(2.5 * EPS)).is_none());
        let d = first_difference_with(&a, &b, &with_tol(1.5 * EPS)).unwrap();
        assert_eq!((d.path.as_str(), d.a, d.b), ("pose.theta", json!(PI - EPS), json!(-PI + EPS)));
        // As plain numbers they are 2π − 2ε apart.
        assert!(first_difference(&a, &b, Tolerance { abs: 6.0, rel: 0.0 }, &[]).is_some());
        let mut seen = Vec::new();
        field_deltas(&a, &b, &ANGLES, &mut |p, d| seen.push((p.to_string(), d.abs)));
        assert_eq!(seen.len(), 1);
        assert_eq!(seen[0].0, "pose.theta");
        assert!((seen[0].1 - 2.0 * EPS).abs() < 1e-12);
    }

    #[test]
    fn a_heading_and_the_same_heading_a_turn_later_are_equal() {
        let a = json!({"mean": {"theta": 0.5}, "reference": {"theta": -3.0}});
        let b = json!({"mean": {"theta": 0.5 + TAU}, "reference": {"theta": -3.0 - 2.0 * TAU}});
        assert!(Delta::between_angles(0.5, 0.5 + TAU).abs < 1e-15);
        assert!(first_difference_with(&a, &b, &with_tol(1e-12)).is_none());
        // Not for replay, which compares bits, nor for a field that is no angle.
        assert!(first_difference(&a, &b, Tolerance { abs: 1e-12, rel: 0.0 }, &[]).is_some());
        let c = json!({"omega": 0.5});
        let e = json!({"omega": 0.5 + TAU});
        assert_eq!(first_difference_with(&c, &e, &with_tol(1e-12)).unwrap().path, "omega");
    }

    /// The quaternion of a planar heading, as `foxglove::Pose::planar` writes it.
    fn planar(theta: f64) -> Value {
        json!({"x": 0.0, "y": 0.0, "z": libm::sin(theta / 2.0), "w": libm::cos(theta / 2.0)})
    }

    #[test]
    fn q_and_minus_q_are_one_orientation() {
        let q = json!({"x": 0.1, "y": -0.2, "z": 0.7, "w": 0.6782329983125268});
        let minus_q = json!({"x": -0.1, "y": 0.2, "z": -0.7, "w": -0.6782329983125268});
        let a = json!({"poses": [{"orientation": q}]});
        let b = json!({"poses": [{"orientation": minus_q}]});
        assert!(first_difference_with(&a, &b, &ANGLES).is_none(), "exactly: −q is q negated");
        let mut seen = Vec::new();
        field_deltas(&a, &b, &ANGLES, &mut |p, d| seen.push((p.to_string(), d.abs)));
        assert_eq!(seen, vec![("poses.0.orientation".to_string(), 0.0)]);
        // Componentwise they are up to 1.4 apart (w by 1.356, z by 1.4).
        assert_eq!(
            first_difference(&a, &b, Tolerance { abs: 1.38, rel: 0.0 }, &[]).unwrap().path,
            "poses.0.orientation.z"
        );
    }

    #[test]
    fn orientations_differ_by_the_rotation_between_them() {
        use std::f64::consts::PI;
        // Headings π − ε and −π + ε: z near +1 and −1, yet 2ε of rotation apart.
        let (p, q) = (planar(PI - EPS), planar(-PI + EPS));
        let d = Delta::between_orientations(
            quaternion(p.as_object().unwrap()).unwrap(),
            quaternion(q.as_object().unwrap()).unwrap(),
        );
        assert!((d.abs - 2.0 * EPS).abs() < 1e-12, "{}", d.abs);
        let a = json!({"poses": [{"orientation": p}]});
        let b = json!({"poses": [{"orientation": q}]});
        assert!(first_difference_with(&a, &b, &with_tol(2.5 * EPS)).is_none());
        let d = first_difference_with(&a, &b, &with_tol(1.5 * EPS)).unwrap();
        assert_eq!(
            (d.path.as_str(), &d.a, &d.b),
            ("poses.0.orientation", &a["poses"][0]["orientation"], &b["poses"][0]["orientation"])
        );
        // A rotation of 1 nrad is found: 2·acos(|p·q|) would round it to 0 or to 21 nrad.
        let tiny = Delta::between_orientations(
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, libm::sin(0.5e-9), libm::cos(0.5e-9)],
        );
        assert!((tiny.abs - 1e-9).abs() < 1e-15, "{}", tiny.abs);
        // Ignoring a component compares the others one by one.
        let ignore = ["poses.0.orientation.w".to_string()];
        let cmp = Comparison { ignore: &ignore, ..with_tol(1.5 * EPS) };
        assert_eq!(first_difference_with(&a, &b, &cmp).unwrap().path, "poses.0.orientation.z");
    }
}
