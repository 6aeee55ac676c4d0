//! Trajectory generation: the virtual leader on a piecewise-constant-curvature path
//! (Assumption 1) and the road-following formation references with spatial coordination.

use crate::config::{PathConfig, RobotConfig};
use crate::controller::angle::{sin_cos, wrap};
use crate::time::secs;
use formlog_schemas::{Pose2D, ReferenceState};
use std::cell::Cell;

/// A rigid planar transform, used to repeat a lap of the path.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Se2 {
    x: f64,
    y: f64,
    theta: f64,
}

impl Se2 {
    const IDENTITY: Se2 = Se2 { x: 0.0, y: 0.0, theta: 0.0 };

    fn apply(&self, p: Pose2D) -> Pose2D {
        self.apply_turned(sin_cos(self.theta), p)
    }
    /// [`Se2::apply`] with sin and cos of the transform's angle already known.
    fn apply_turned(&self, (s, c): (f64, f64), p: Pose2D) -> Pose2D {
        Pose2D {
            x: self.x + c * p.x - s * p.y,
            y: self.y + s * p.x + c * p.y,
            theta: wrap(self.theta + p.theta),
        }
    }
    #[cfg(test)]
    fn compose(&self, other: &Se2) -> Se2 {
        let p = self.apply(Pose2D { x: other.x, y: other.y, theta: other.theta });
        Se2 { x: p.x, y: p.y, theta: p.theta }
    }
    fn inverse(&self) -> Se2 {
        let (s, c) = sin_cos(self.theta);
        Se2 { x: -(c * self.x + s * self.y), y: s * self.x - c * self.y, theta: wrap(-self.theta) }
    }
    /// The transform applied `k` times (negative: the inverse), in closed form: the
    /// rotation is kφ and the translation Σ_{i<k} R(iφ)·t = t·(1 − e^{ikφ}) / (1 − e^{iφ}).
    fn power(&self, k: i64) -> Se2 {
        if k == 0 {
            return Se2::IDENTITY;
        }
        let step = if k > 0 { *self } else { self.inverse() };
        let n = k.unsigned_abs() as f64;
        if step.theta.abs() < 1e-12 {
            return Se2 { x: n * step.x, y: n * step.y, theta: wrap(n * step.theta) };
        }
        let (s1, c1) = sin_cos(step.theta);
        let (sn, cn) = sin_cos(n * step.theta);
        // (1 − e^{inφ}) / (1 − e^{iφ}) as a complex number (re, im).
        let (ar, ai) = (1.0 - cn, -sn);
        let (br, bi) = (1.0 - c1, -s1);
        let d = br * br + bi * bi;
        let (qr, qi) = ((ar * br + ai * bi) / d, (ai * br - ar * bi) / d);
        Se2 { x: step.x * qr - step.y * qi, y: step.x * qi + step.y * qr, theta: wrap(n * step.theta) }
    }

    fn from_to(a: Pose2D, b: Pose2D) -> Se2 {
        // The transform T with T·a = b.
        let rot = Se2 { x: 0.0, y: 0.0, theta: b.theta - a.theta };
        let ra = rot.apply(a);
        Se2 { x: b.x - ra.x, y: b.y - ra.y, theta: wrap(b.theta - a.theta) }
    }
}

/// Pose after driving `u` metres along an arc of curvature `k` from `p`.
fn along_arc(p: Pose2D, k: f64, u: f64) -> Pose2D {
    along_arc_turned(p, sin_cos(p.theta), k, u)
}

/// [`along_arc`] with sin and cos of the start heading already known.
fn along_arc_turned(p: Pose2D, (s0, c0): (f64, f64), k: f64, u: f64) -> Pose2D {
    if k == 0.0 {
        return Pose2D { x: p.x + u * c0, y: p.y + u * s0, theta: p.theta };
    }
    let th = p.theta + k * u;
    let (s1, c1) = sin_cos(th);
    Pose2D { x: p.x + (s1 - s0) / k, y: p.y - (c1 - c0) / k, theta: wrap(th) }
}

#[derive(Debug, Clone)]
struct Segment {
    start_s: f64,
    length: f64,
    curvature: f64,
    start: Pose2D,
    /// sin and cos of the start heading.
    start_turn: (f64, f64),
}

/// The virtual leader's path: arcs driven at constant speed, repeated lap after lap.
/// Arc length before t = 0 is on the previous lap, so robots behind the leader start on it.
#[derive(Debug, Clone)]
pub struct LeaderPath {
    speed: f64,
    segments: Vec<Segment>,
    lap_length: f64,
    /// Transform from the start of one lap to the start of the next (identity for a closed circuit).
    lap: Se2,
    /// The last lap asked for, its transform (`lap` to that power) and the transform's sin
    /// and cos: consecutive instants are almost always on the same lap.
    last_lap: Cell<(i64, Se2, (f64, f64))>,
}

impl LeaderPath {
    /// Builds the path of a validated config.
    pub fn new(cfg: &PathConfig) -> Self {
        let mut pose = Pose2D { x: cfg.start[0], y: cfg.start[1], theta: wrap(cfg.start[2]) };
        let start = pose;
        let mut s = 0.0;
        let mut segments = Vec::with_capacity(cfg.segments.len());
        for seg in &cfg.segments {
            segments.push(Segment {
                start_s: s,
                length: seg.length,
                curvature: seg.curvature,
                start: pose,
                start_turn: sin_cos(pose.theta),
            });
            pose = along_arc(pose, seg.curvature, seg.length);
            s += seg.length;
        }
        LeaderPath {
            speed: cfg.speed,
            segments,
            lap_length: s,
            lap: Se2::from_to(start, pose),
            last_lap: Cell::new((0, Se2::IDENTITY, sin_cos(0.0))),
        }
    }

    /// Leader speed v_L, m/s.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Pose and curvature at arc length `s` (any sign) along the repeated path.
    pub fn at_arc_length(&self, s: f64) -> (Pose2D, f64) {
        let lap = libm::floor(s / self.lap_length);
        let local = (s - lap * self.lap_length).clamp(0.0, self.lap_length);
        let idx = self.segments.partition_point(|seg| seg.start_s <= local).saturating_sub(1);
        let seg = &self.segments[idx];
        let p =
            along_arc_turned(seg.start, seg.start_turn, seg.curvature, (local - seg.start_s).min(seg.length));
        let (transform, turn) = self.lap_transform(lap as i64);
        (transform.apply_turned(turn, p), seg.curvature)
    }

    /// The transform to lap `n` and its sin and cos.
    fn lap_transform(&self, n: i64) -> (Se2, (f64, f64)) {
        let (last, transform, turn) = self.last_lap.get();
        if last == n {
            return (transform, turn);
        }
        let transform = self.lap.power(n);
        let turn = sin_cos(transform.theta);
        self.last_lap.set((n, transform, turn));
        (transform, turn)
    }
}

/// The references of every robot in the road-following formation (§4).
#[derive(Debug, Clone)]
pub struct Formation {
    path: LeaderPath,
    slots: Vec<(f64, f64)>,
    /// Per robot, the last two references computed, by instant: a decision asks for the
    /// reference at t_k twice and at t_{k+1} once, and the next decision for t_{k+1} again.
    recent: Vec<Cell<[(u64, ReferenceState); 2]>>,
}

/// An instant no reference is asked for (the run ends long before).
const NO_INSTANT: u64 = u64::MAX;

impl Formation {
    /// Builds the formation of a validated config.
    pub fn new(path: &PathConfig, robots: &[RobotConfig]) -> Self {
        let none = (NO_INSTANT, ReferenceState { x: 0.0, y: 0.0, theta: 0.0, v: 0.0, omega: 0.0 });
        Formation {
            path: LeaderPath::new(path),
            slots: robots.iter().map(|r| (r.behind, r.lateral)).collect(),
            recent: robots.iter().map(|_| Cell::new([none; 2])).collect(),
        }
    }

    /// Reference of robot `index` (0-based) at `t_ns`: the leader's path point `behind`
    /// metres back, shifted `lateral` metres to the left, with v_r = v_L − ω_L·lateral and
    /// ω_r = ω_L (piecewise constant, Assumption 1).
    pub fn reference(&self, index: usize, t_ns: u64) -> ReferenceState {
        let recent = self.recent[index].get();
        if let Some((_, r)) = recent.iter().find(|(t, _)| *t == t_ns && t_ns != NO_INSTANT) {
            return *r;
        }
        let r = self.compute_reference(index, t_ns);
        self.recent[index].set([(t_ns, r), recent[0]]);
        r
    }

    fn compute_reference(&self, index: usize, t_ns: u64) -> ReferenceState {
        let (behind, lateral) = self.slots[index];
        let v_l = self.path.speed();
        let (p, k) = self.path.at_arc_length(v_l * secs(t_ns) - behind);
        let (s, c) = sin_cos(p.theta);
        let omega = v_l * k;
        ReferenceState {
            x: p.x - lateral * s,
            y: p.y + lateral * c,
            theta: p.theta,
            v: v_l - omega * lateral,
            omega,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;

    fn formation() -> Formation {
        let c = config::load("paper-lab", &[]).unwrap();
        Formation::new(&c.path, &c.robots)
    }

    #[test]
    fn initial_references_are_the_papers() {
        let f = formation();
        let want = [(-2.1, -0.6), (-1.1, -0.2), (-1.1, -1.0)];
        for (i, (x, y)) in want.iter().enumerate() {
            let r = f.reference(i, 0);
            assert!((r.x - x).abs() < 1e-12 && (r.y - y).abs() < 1e-12, "R{}: {r:?}", i + 1);
            assert!(r.theta.abs() < 1e-12);
        }
    }

    #[test]
    fn the_circuit_is_closed_and_laps_repeat() {
        let c = config::load("paper-lab", &[]).unwrap();
        let path = LeaderPath::new(&c.path);
        let (p0, _) = path.at_arc_length(0.0);
        let (p1, _) = path.at_arc_length(path.lap_length);
        let (p2, _) = path.at_arc_length(2.0 * path.lap_length + 0.5);
        let (p3, _) = path.at_arc_length(0.5);
        assert!((p0.x - p1.x).abs() < 1e-9 && (p0.y - p1.y).abs() < 1e-9);
        assert!((p2.x - p3.x).abs() < 1e-9 && (p2.y - p3.y).abs() < 1e-9);
        // Before the start: the last straight, 0.5 m behind.
        let (pb, k) = path.at_arc_length(-0.5);
        assert!((pb.x + 1.6).abs() < 1e-9 && (pb.y + 0.6).abs() < 1e-9 && k == 0.0);
    }

    #[test]
    fn lap_power_equals_repeated_composition() {
        let t = Se2 { x: 0.3, y: -0.2, theta: 0.7 };
        for k in [-5i64, -1, 0, 1, 2, 7] {
            let mut want = Se2::IDENTITY;
            let step = if k >= 0 { t } else { t.inverse() };
            for _ in 0..k.unsigned_abs() {
                want = want.compose(&step);
            }
            let got = t.power(k);
            assert!((got.x - want.x).abs() < 1e-12 && (got.y - want.y).abs() < 1e-12, "k = {k}");
            assert!(wrap(got.theta - want.theta).abs() < 1e-12);
        }
        let pure = Se2 { x: 1.0, y: 2.0, theta: 0.0 };
        assert_eq!(pure.power(3), Se2 { x: 3.0, y: 6.0, theta: 0.0 });
    }

    #[test]
    fn lateral_tracks_have_the_curvature_adjusted_speed() {
        let f = formation();
        // 10 s in: the leader (0.2 m/s) is 2 m along, on the left loop (κ = 1).
        let t = 10_000_000_000;
        let r2 = f.reference(1, t);
        let r3 = f.reference(2, t);
        assert!((r2.omega - 0.2).abs() < 1e-15 && (r3.omega - 0.2).abs() < 1e-15);
        assert!((r2.v - 0.12).abs() < 1e-15, "inner track: 0.2 − 0.2·0.4");
        assert!((r3.v - 0.28).abs() < 1e-15, "outer track: 0.2 + 0.2·0.4");
        // At 9 s R1, 1 m behind, is 0.8 m along the first straight: heading 0, κ = 0 → ω = 0.
        let r1 = f.reference(0, 9_000_000_000);
        assert!((r1.x + 0.3).abs() < 1e-12 && (r1.y + 0.6).abs() < 1e-12 && r1.omega == 0.0);
    }

    #[test]
    fn reference_velocity_matches_its_motion() {
        // The reference pose moves with (v_r, ω_r): a finite difference agrees.
        let f = formation();
        for i in 0..3 {
            for t in [3_000_000_000u64, 12_000_000_000, 40_000_000_000] {
                let a = f.reference(i, t);
                let b = f.reference(i, t + 1_000_000);
                let speed = libm::hypot(b.x - a.x, b.y - a.y) / 1e-3;
                assert!((speed - a.v).abs() < 1e-6, "robot {i} t {t}: {speed} vs {}", a.v);
            }
        }
    }
}
