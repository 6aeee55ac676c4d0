//! The unscented Kalman filter of one robot's pose (x, y, θ) (§5.2).
//!
//! It predicts with the commands the Centre scheduled for the robot (each effective from
//! its instant t_k), corrects each measurement at its acquisition time, and folds in a
//! measurement that arrives out of order by re-running the corrections after it.
//! θ is averaged on the circle and its residuals are wrapped.

use crate::config::EstimatorConfig;
use crate::controller::angle::{sin_cos, wrap};
use crate::controller::control::Motion;
use crate::time::{secs, secs_between};
use formlog_schemas::Pose2D;
use nalgebra::{Matrix3, Vector3};
use std::cell::Cell;
use std::collections::VecDeque;
use std::f64::consts::PI;

/// How many past corrections are kept to fold in a late measurement.
pub const HISTORY: usize = 32;

/// Commands older than every kept correction leave the schedule this many at a time.
const TRIM_BATCH: usize = 16;

/// UKF scaling: α = 1, κ = 0 (λ = 0), β = 2, for n = 3.
const N: usize = 3;
const LAMBDA: f64 = 0.0;
const BETA: f64 = 2.0;

/// A Gaussian pose estimate at an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The instant, ns.
    pub t_ns: u64,
    /// Mean (x m, y m, θ rad).
    pub mean: Pose2D,
    /// Covariance of (x, y, θ).
    pub cov: Matrix3<f64>,
    /// True when the covariance had to be repaired (see [`repair_covariance`]).
    pub fallback: bool,
}

/// What folding a measurement did.
#[derive(Debug, Clone, PartialEq)]
pub enum Folded {
    /// The estimate at the measurement's acquisition time after the correction.
    Corrected(Estimate),
    /// Older than every kept correction: dropped.
    Stale,
}

/// A command the robot follows from `at` on, with the motion of its last-used piece
/// (the same pieces are predicted again at every decision; the cache spares the trig).
#[derive(Debug, Clone)]
struct Scheduled {
    at: u64,
    v: f64,
    omega: f64,
    /// (piece length ns, its motion).
    piece: Cell<Option<(u64, Motion)>>,
}

impl Scheduled {
    fn piece(&self, dt_ns: u64) -> Motion {
        match self.piece.get() {
            Some((d, m)) if d == dt_ns => m,
            _ => {
                let dt = secs(dt_ns);
                let m = Motion::arc(self.v, self.omega, dt, sin_cos(self.omega * dt));
                self.piece.set(Some((dt_ns, m)));
                m
            }
        }
    }
}

/// One robot's filter.
#[derive(Debug, Clone)]
pub struct Ukf {
    q: Matrix3<f64>,
    r: Matrix3<f64>,
    exact: bool,
    /// Corrected estimates in acquisition order, each with the measurement that made it.
    history: VecDeque<(Estimate, Pose2D)>,
    /// Scheduled commands, in time order.
    commands: Vec<Scheduled>,
    /// The sigma basis of the last estimate predicted from: each correction is predicted
    /// from twice, for the decision after it and for the next measurement's fold.
    last_basis: Cell<Option<(Estimate, SigmaBasis)>>,
}

fn to_vec(p: Pose2D) -> Vector3<f64> {
    Vector3::new(p.x, p.y, p.theta)
}
fn to_pose(v: &Vector3<f64>) -> Pose2D {
    Pose2D { x: v[0], y: v[1], theta: wrap(v[2]) }
}

/// Repairs a covariance that lost positive definiteness: symmetrize, then add growing
/// jitter to the diagonal; if that fails, reset to `fallback`. Returns the matrix and
/// whether a repair was needed.
pub fn repair_covariance(p: Matrix3<f64>, fallback: Matrix3<f64>) -> (Matrix3<f64>, bool) {
    if p.iter().all(|v| *v == 0.0) || p.cholesky().is_some() {
        return (p, false);
    }
    let sym = (p + p.transpose()) * 0.5;
    let mut jitter = 1e-12;
    while jitter <= 1e-3 {
        let candidate = sym + Matrix3::identity() * jitter;
        if candidate.iter().all(|v| v.is_finite()) && candidate.cholesky().is_some() {
            return (candidate, true);
        }
        jitter *= 100.0;
    }
    (fallback, true)
}

/// The sigma points of N(mean, cov) other than the mean, as offsets from it: point ±j is
/// the mean ± column j of the Cholesky factor of (n + λ)·cov (all zero for a zero
/// covariance, or one that has none).
fn sigma_offsets(cov: &Matrix3<f64>) -> [Vector3<f64>; N] {
    if cov.iter().all(|v| *v == 0.0) {
        return [Vector3::zeros(); N];
    }
    let l = (cov * (N as f64 + LAMBDA)).cholesky().map(|c| c.l()).unwrap_or_else(Matrix3::zeros);
    [0, 1, 2].map(|j| l.column(j).into_owned())
}

fn weights() -> (f64, f64, f64) {
    let n = N as f64;
    let w0m = LAMBDA / (n + LAMBDA);
    // 1 − α² + β with α = 1.
    let w0c = w0m + BETA;
    let wi = 1.0 / (2.0 * (n + LAMBDA));
    (w0m, w0c, wi)
}

fn residual(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(a[0] - b[0], a[1] - b[1], wrap(a[2] - b[2]))
}

/// What moving an estimate's sigma points needs before the motion: the ± pairs' offsets
/// and the sine and cosine of every point's heading. Point ±j heads θ ± l_j, so its sine
/// and cosine come from those of θ and of l_j by the angle-addition formulas: four
/// `sincos` for seven headings.
#[derive(Debug, Clone, Copy)]
struct SigmaBasis {
    offsets: [Vector3<f64>; N],
    /// sin and cos of the central heading θ.
    centre: (f64, f64),
    /// sin and cos of each pair's heading offset l_j.
    pairs: [(f64, f64); N],
}

impl SigmaBasis {
    fn of(e: &Estimate) -> Self {
        let offsets = sigma_offsets(&e.cov);
        SigmaBasis { offsets, centre: sin_cos(e.mean.theta), pairs: offsets.map(|o| sin_cos(o[2])) }
    }

    /// The sigma points moved by a motion: (x, y) of the central point, then of each ± pair.
    fn moved(&self, mean: Pose2D, motion: &Motion) -> [[f64; 2]; 2 * N + 1] {
        let (s0, c0) = self.centre;
        let mut out = [[0.0; 2]; 2 * N + 1];
        let (x, y) = motion.apply(mean.x, mean.y, s0, c0);
        out[0] = [x, y];
        for (j, (o, &(sl, cl))) in self.offsets.iter().zip(&self.pairs).enumerate() {
            let (x, y) = motion.apply(mean.x + o[0], mean.y + o[1], s0 * cl + c0 * sl, c0 * cl - s0 * sl);
            out[1 + j] = [x, y];
            let (x, y) = motion.apply(mean.x - o[0], mean.y - o[1], s0 * cl - c0 * sl, c0 * cl + s0 * sl);
            out[1 + N + j] = [x, y];
        }
        out
    }
}

impl Ukf {
    /// A filter with the noise model of the config; it starts at its first measurement.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        let r = Matrix3::from_diagonal(&Vector3::new(
            cfg.r_xy * cfg.r_xy,
            cfg.r_xy * cfg.r_xy,
            cfg.r_theta * cfg.r_theta,
        ));
        Ukf {
            q: Matrix3::from_diagonal(&Vector3::new(cfg.q_xy, cfg.q_xy, cfg.q_theta)),
            r,
            exact: cfg.r_xy == 0.0 && cfg.r_theta == 0.0,
            history: VecDeque::with_capacity(HISTORY),
            commands: Vec::new(),
            last_basis: Cell::new(None),
        }
    }

    /// Registers a command the robot will follow from `effective_at_ns` on.
    pub fn schedule_command(&mut self, effective_at_ns: u64, v: f64, omega: f64) {
        let at = self.commands.partition_point(|c| c.at <= effective_at_ns);
        self.commands.insert(at, Scheduled { at: effective_at_ns, v, omega, piece: Cell::new(None) });
    }

    /// The motion the scheduled commands drive from `from_ns` to `to_ns` (at rest before
    /// the first command).
    fn motion(&self, from_ns: u64, to_ns: u64) -> Motion {
        let mut motion = Motion::NONE;
        let mut t = from_ns;
        // Commands [..next] are in effect at t.
        let mut next = self.commands.partition_point(|c| c.at <= t);
        while t < to_ns {
            let until = self.commands.get(next).map_or(to_ns, |c| c.at.min(to_ns));
            if let Some(c) = next.checked_sub(1).map(|i| &self.commands[i]) {
                motion.then(&c.piece(until - t));
            }
            t = until;
            next += 1;
        }
        motion
    }

    /// Propagates an estimate to `t_ns` through the scheduled commands: every sigma point
    /// rides the exact arcs of every constant-command piece (composed once into one rigid
    /// motion), and the process noise of the whole interval is added once.
    ///
    /// Every sigma point turns by the same angle, so the heading offsets ±l_j of the ± pairs
    /// survive the prediction unchanged. The pairs' sines cancel, so the circular mean of
    /// the headings is the central heading turned, or that plus π when the spread is so
    /// wide that Σ cos l_j < 0 (|l_j| past 90°); each heading residual is ±l_j less that
    /// (the unscented transform of the headings, evaluated exactly).
    fn predict(&self, from: &Estimate, t_ns: u64) -> Estimate {
        if t_ns <= from.t_ns {
            return *from;
        }
        let motion = self.motion(from.t_ns, t_ns);
        let basis = self.basis(from);
        let offsets = basis.offsets;
        let pts = basis.moved(from.mean, &motion);
        let (w0m, w0c, wi) = weights();
        // The mean relative to the central point, so equal points give exactly that point.
        let (mut dx, mut dy) = (0.0, 0.0);
        for (i, p) in pts.iter().enumerate() {
            let w = if i == 0 { w0m } else { wi };
            dx += w * (p[0] - pts[0][0]);
            dy += w * (p[1] - pts[0][1]);
        }
        let across = if basis.pairs.iter().map(|&(_, cos)| cos).sum::<f64>() < 0.0 { PI } else { 0.0 };
        let mean = Vector3::new(pts[0][0] + dx, pts[0][1] + dy, from.mean.theta + motion.dtheta + across);
        let heading = |i: usize| match i {
            0 => wrap(-across),
            i if i <= N => wrap(offsets[i - 1][2] - across),
            i => wrap(-offsets[i - 1 - N][2] - across),
        };
        let mut cov = Matrix3::zeros();
        for (i, p) in pts.iter().enumerate() {
            let d = Vector3::new(p[0] - mean[0], p[1] - mean[1], heading(i));
            cov += d * d.transpose() * if i == 0 { w0c } else { wi };
        }
        let dt = secs_between(from.t_ns, t_ns);
        let (cov, repaired) = repair_covariance(cov + self.q * dt, self.r + self.q * dt);
        Estimate { t_ns, mean: to_pose(&mean), cov, fallback: from.fallback || repaired }
    }

    fn basis(&self, e: &Estimate) -> SigmaBasis {
        match self.last_basis.get() {
            Some((cached, basis)) if cached == *e => basis,
            _ => {
                let basis = SigmaBasis::of(e);
                self.last_basis.set(Some((*e, basis)));
                basis
            }
        }
    }

    /// The correction by a measurement of the pose itself. With a measurement model that is
    /// the identity, the unscented transform is exact: its sigma points give back the prior
    /// mean, the innovation covariance P + R and the cross covariance P, so the UKF's
    /// correction is the Kalman update, computed here in closed form (θ's innovation wrapped).
    fn correct(&self, prior: &Estimate, z: Pose2D) -> Estimate {
        if self.exact {
            return Estimate { t_ns: prior.t_ns, mean: z, cov: Matrix3::zeros(), fallback: false };
        }
        let mean = to_vec(prior.mean);
        let s = prior.cov + self.r;
        let Some(s_inv) = s.try_inverse() else {
            return Estimate { t_ns: prior.t_ns, mean: z, cov: self.r, fallback: true };
        };
        let k = prior.cov * s_inv;
        let m = mean + k * residual(&to_vec(z), &mean);
        let cov = prior.cov - k * s * k.transpose();
        let (cov, repaired) = repair_covariance(cov, self.r);
        Estimate { t_ns: prior.t_ns, mean: to_pose(&m), cov, fallback: repaired }
    }

    /// Folds in a measurement acquired at `acquired_ns`, in acquisition order even when it
    /// arrives late.
    pub fn fold(&mut self, acquired_ns: u64, z: Pose2D) -> Folded {
        let z = Pose2D { theta: wrap(z.theta), ..z };
        if self.history.is_empty() {
            // The first measurement initializes the filter with the measurement's covariance.
            let cov = if self.exact { Matrix3::zeros() } else { self.r };
            let e = Estimate { t_ns: acquired_ns, mean: z, cov, fallback: false };
            self.history.push_back((e, z));
            return Folded::Corrected(e);
        }
        let at = self.history.partition_point(|(e, _)| e.t_ns <= acquired_ns);
        if at == 0 {
            return Folded::Stale;
        }
        // Undo the corrections after a late measurement, then redo them in order.
        let redo: Vec<(Estimate, Pose2D)> =
            if at == self.history.len() { Vec::new() } else { self.history.drain(at..).collect() };
        let out = self.fold_after_last(acquired_ns, z);
        for (e, zr) in redo {
            self.fold_after_last(e.t_ns, zr);
        }
        while self.history.len() > HISTORY {
            self.history.pop_front();
        }
        if let Some((oldest, _)) = self.history.front() {
            // Keep the command in effect at the oldest kept estimate and every later one;
            // the older ones are never read again, and leave in batches (one shift of the
            // vector per batch, not per measurement).
            let keep_from = self.commands.partition_point(|c| c.at <= oldest.t_ns).saturating_sub(1);
            if keep_from >= TRIM_BATCH {
                self.commands.drain(..keep_from);
            }
        }
        Folded::Corrected(out)
    }

    fn fold_after_last(&mut self, t_ns: u64, z: Pose2D) -> Estimate {
        let last = self.history.back().expect("initialized").0;
        let prior = self.predict(&last, t_ns);
        let post = self.correct(&prior, z);
        self.history.push_back((post, z));
        post
    }

    /// Forgets every correction: the next measurement starts the filter again, as the
    /// first did (the scheduled commands are kept: the robot still follows them).
    pub fn restart(&mut self) {
        self.history.clear();
    }

    /// The normalized innovation squared νᵀ(P + R)⁻¹ν of a measurement `z` acquired at
    /// `acquired_ns`, against the prior there (the last correction before it, predicted):
    /// χ²-distributed with 3 degrees of freedom when the filter's model holds. `None` before
    /// the first measurement, for a measurement older than every kept correction, and for
    /// exact measurements (no noise to normalize by).
    pub fn innovation_nis(&self, acquired_ns: u64, z: Pose2D) -> Option<f64> {
        if self.exact {
            return None;
        }
        let at = self.history.partition_point(|(e, _)| e.t_ns <= acquired_ns);
        let base = self.history.get(at.checked_sub(1)?)?.0;
        let prior = self.predict(&base, acquired_ns);
        let s_inv = (prior.cov + self.r).try_inverse()?;
        let nu = residual(&to_vec(z), &to_vec(prior.mean));
        Some(nu.dot(&(s_inv * nu)))
    }

    /// The estimate at `t_ns` (≥ the last correction) predicted through the scheduled
    /// commands. `None` before the first measurement.
    pub fn estimate_at(&self, t_ns: u64) -> Option<Estimate> {
        let idx = self.history.partition_point(|(e, _)| e.t_ns <= t_ns);
        let base = self.history.get(idx.saturating_sub(1))?.0;
        Some(self.predict(&base, t_ns.max(base.t_ns)))
    }
}

/// A covariance as 9 numbers, row-major.
pub fn row_major(m: &Matrix3<f64>) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[r * 3 + c] = m[(r, c)];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::control::integrate_arc;
    use std::f64::consts::PI;

    fn cfg() -> EstimatorConfig {
        EstimatorConfig { q_xy: 1e-4, q_theta: 1e-3, r_xy: 0.01, r_theta: 0.02 }
    }
    fn pose(x: f64, y: f64, theta: f64) -> Pose2D {
        Pose2D { x, y, theta }
    }
    const S: u64 = 1_000_000_000;

    #[test]
    fn exact_measurements_give_the_truth() {
        let mut f = Ukf::new(&EstimatorConfig { q_xy: 0.0, q_theta: 0.0, r_xy: 0.0, r_theta: 0.0 });
        f.schedule_command(0, 0.3, 0.2);
        f.fold(0, pose(0.0, 0.0, 0.0));
        let truth = integrate_arc(pose(0.0, 0.0, 0.0), 0.3, 0.2, 2.0);
        // Prediction with an exact model and zero noise is the truth; so is the correction.
        let e = f.estimate_at(2 * S).unwrap();
        assert!((e.mean.x - truth.x).abs() < 1e-12 && (e.mean.y - truth.y).abs() < 1e-12);
        let Folded::Corrected(c) = f.fold(2 * S, truth) else { panic!() };
        assert_eq!(c.mean, truth);
        assert_eq!(f.estimate_at(2 * S).unwrap().mean, truth);
    }

    #[test]
    fn heading_through_plus_minus_pi() {
        // A robot turning through θ = π: measurements on either side of the cut must not
        // pull the estimate towards 0.
        let mut f = Ukf::new(&cfg());
        let w = 0.5;
        f.schedule_command(0, 0.2, w);
        let start = pose(0.0, 0.0, PI - 0.3);
        f.fold(0, start);
        for k in 1..=12 {
            let t = k as u64 * S / 10;
            let truth = integrate_arc(start, 0.2, w, t as f64 * 1e-9);
            let Folded::Corrected(e) = f.fold(t, truth) else { panic!() };
            let err = wrap(e.mean.theta - truth.theta).abs();
            assert!(err < 1e-3, "step {k}: estimate {} truth {}", e.mean.theta, truth.theta);
            assert!(e.mean.theta > -PI && e.mean.theta <= PI);
        }
        // The heading crossed the cut: the truth is now near −π + 0.3.
        let last = f.estimate_at(12 * S / 10).unwrap();
        assert!(last.mean.theta < -PI + 0.4, "{}", last.mean.theta);
        assert!(last.cov[(2, 2)] < 0.02 * 0.02, "θ variance shrinks with measurements");
    }

    #[test]
    fn late_measurement_is_folded_in_acquisition_order() {
        let zs =
            [(S, pose(0.21, 0.0, 0.01)), (2 * S, pose(0.39, 0.01, 0.0)), (3 * S, pose(0.61, -0.01, 0.02))];
        let mut in_order = Ukf::new(&cfg());
        let mut late = Ukf::new(&cfg());
        for f in [&mut in_order, &mut late] {
            f.schedule_command(0, 0.2, 0.0);
            f.fold(0, pose(0.0, 0.0, 0.0));
        }
        for (t, z) in zs {
            in_order.fold(t, z);
        }
        // The 2 s measurement arrives after the 3 s one.
        late.fold(zs[0].0, zs[0].1);
        late.fold(zs[2].0, zs[2].1);
        let Folded::Corrected(mid) = late.fold(zs[1].0, zs[1].1) else { panic!() };
        assert_eq!(mid.t_ns, 2 * S);
        let a = in_order.estimate_at(4 * S).unwrap();
        let b = late.estimate_at(4 * S).unwrap();
        assert_eq!(a.mean, b.mean);
        assert_eq!(a.cov, b.cov);
        // One older than every kept correction is dropped, not misapplied.
        let mut f = Ukf::new(&cfg());
        f.fold(5 * S, pose(1.0, 0.0, 0.0));
        assert_eq!(f.fold(S, pose(0.0, 0.0, 0.0)), Folded::Stale);
    }

    /// The unscented transform done the long way, independently of `predict`'s shortcuts:
    /// the seven sigma points each driven through every piece by `integrate_arc`, their
    /// mean with θ averaged on the circle, and their weighted covariance.
    fn unscented_by_hand(
        mean: Pose2D,
        cov: Matrix3<f64>,
        pieces: &[(f64, f64, f64)],
    ) -> (Pose2D, Matrix3<f64>) {
        let l = (cov * 3.0).cholesky().unwrap().l();
        let mut pts = vec![mean];
        for sign in [1.0, -1.0] {
            for j in 0..3 {
                pts.push(pose(
                    mean.x + sign * l[(0, j)],
                    mean.y + sign * l[(1, j)],
                    mean.theta + sign * l[(2, j)],
                ));
            }
        }
        for p in &mut pts {
            for &(v, w, dt) in pieces {
                *p = integrate_arc(*p, v, w, dt);
            }
        }
        let (w0, wi) = (2.0, 1.0 / 6.0);
        let (mut x, mut y, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
        for p in &pts[1..] {
            x += wi * p.x;
            y += wi * p.y;
            let (sin, cos) = sin_cos(p.theta);
            s += wi * sin;
            c += wi * cos;
        }
        let m = pose(x, y, libm::atan2(s, c));
        let mut p = Matrix3::zeros();
        for (i, q) in pts.iter().enumerate() {
            let d = Vector3::new(q.x - m.x, q.y - m.y, wrap(q.theta - m.theta));
            p += d * d.transpose() * if i == 0 { w0 } else { wi };
        }
        (m, p)
    }

    #[test]
    fn prediction_is_the_unscented_transform_of_the_arcs() {
        let cfg = EstimatorConfig { q_xy: 0.0, q_theta: 0.0, r_xy: 0.05, r_theta: 0.3 };
        let mut f = Ukf::new(&cfg);
        // Commands from 0, 0.3 s and 0.35 s; the prediction from 0.1 s to 1.2 s rides
        // pieces of 0.2, 0.05 and 0.85 s.
        f.schedule_command(0, 0.3, 0.8);
        f.schedule_command(3 * S / 10, 0.5, -1.5);
        f.schedule_command(35 * S / 100, 0.2, 0.0);
        let start = pose(1.0, -2.0, 3.0);
        f.fold(S / 10, start);
        let e = f.estimate_at(12 * S / 10).unwrap();
        let r = Matrix3::from_diagonal(&Vector3::new(0.05 * 0.05, 0.05 * 0.05, 0.3 * 0.3));
        let (m, p) = unscented_by_hand(start, r, &[(0.3, 0.8, 0.2), (0.5, -1.5, 0.05), (0.2, 0.0, 0.85)]);
        assert!((e.mean.x - m.x).abs() < 1e-13 && (e.mean.y - m.y).abs() < 1e-13, "{:?} vs {m:?}", e.mean);
        assert!(wrap(e.mean.theta - m.theta).abs() < 1e-13);
        assert!((e.cov - p).abs().max() < 1e-13, "{} vs {p}", e.cov);
        // From correlated errors (every Cholesky column mixes position and heading), and
        // from a heading spread past 90° (the circular mean turns round by π).
        let correlated = Matrix3::new(0.04, 0.01, 0.02, 0.01, 0.09, -0.03, 0.02, -0.03, 0.05);
        // (Cholesky θ entries of 3P: 2.60, 2.60 and 3.67 rad, so Σ cos l_j < 0.)
        let wide = Matrix3::new(0.04, 0.0, 0.3, 0.0, 0.04, 0.3, 0.3, 0.3, 9.0);
        for cov in [correlated, wide] {
            let from = Estimate { t_ns: S / 10, mean: start, cov, fallback: false };
            let e = f.predict(&from, 12 * S / 10);
            let (m, p) =
                unscented_by_hand(start, cov, &[(0.3, 0.8, 0.2), (0.5, -1.5, 0.05), (0.2, 0.0, 0.85)]);
            assert!(
                (e.mean.x - m.x).abs() < 1e-13 && (e.mean.y - m.y).abs() < 1e-13,
                "{:?} vs {m:?}",
                e.mean
            );
            assert!(wrap(e.mean.theta - m.theta).abs() < 1e-13, "{} vs {}", e.mean.theta, m.theta);
            assert!((e.cov - p).abs().max() < 1e-12, "{} vs {p}", e.cov);
        }
    }

    #[test]
    fn correction_is_the_unscented_update() {
        // A prior with correlated errors, corrected by a measurement across θ = ±π: the
        // update the sigma points give (by hand, with the identity measurement model).
        let cfg = EstimatorConfig { q_xy: 0.0, q_theta: 0.0, r_xy: 0.1, r_theta: 0.2 };
        let f = Ukf::new(&cfg);
        let cov = Matrix3::new(0.04, 0.01, 0.002, 0.01, 0.09, -0.003, 0.002, -0.003, 0.05);
        let prior = Estimate { t_ns: 0, mean: pose(1.0, 2.0, 3.1), cov, fallback: false };
        let z = pose(1.1, 1.9, -3.1);
        let post = f.correct(&prior, z);
        // Sigma points x ± columns of chol(3P); weights 2 (centre, covariance only), 1/6.
        let l = (cov * 3.0).cholesky().unwrap().l();
        let (mut s, mut cxz) = (f.r, Matrix3::zeros());
        for sign in [1.0, -1.0] {
            for j in 0..3 {
                let d = l.column(j) * sign;
                s += d * d.transpose() / 6.0;
                cxz += d * d.transpose() / 6.0;
            }
        }
        let k = cxz * s.try_inverse().unwrap();
        let innovation = Vector3::new(0.1, -0.1, wrap(-3.1 - 3.1));
        let m = Vector3::new(1.0, 2.0, 3.1) + k * innovation;
        assert!((post.mean.x - m[0]).abs() < 1e-14 && (post.mean.y - m[1]).abs() < 1e-14);
        assert!(wrap(post.mean.theta - m[2]).abs() < 1e-14);
        assert!((post.cov - (cov - k * s * k.transpose())).abs().max() < 1e-14);
        // The innovation went the short way round: θ moved up through π, not down past 0.
        assert!(post.mean.theta > 3.1 || post.mean.theta < -3.0, "{}", post.mean.theta);
    }

    #[test]
    fn covariance_fallback_is_defined() {
        let fallback = Matrix3::identity() * 0.5;
        // Indefinite: repaired by jitter is impossible (eigenvalue −1), so reset.
        let bad = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0));
        let (p, repaired) = repair_covariance(bad, fallback);
        assert!(repaired && p == fallback);
        // Semi-definite (a zero eigenvalue): jitter makes it definite.
        let semi = Matrix3::from_diagonal(&Vector3::new(1.0, 0.0, 1.0));
        let (p, repaired) = repair_covariance(semi, fallback);
        assert!(repaired && p.cholesky().is_some() && (p[(0, 0)] - 1.0).abs() < 1e-6);
        // NaN: reset.
        let (p, repaired) = repair_covariance(Matrix3::from_element(f64::NAN), fallback);
        assert!(repaired && p == fallback);
        // Healthy: untouched.
        let good = Matrix3::identity();
        assert_eq!(repair_covariance(good, fallback), (good, false));
    }

    #[test]
    fn filter_reduces_noise() {
        // Straight motion with noisy measurements: the estimate is closer than the measurements.
        let noise = crate::sim::noise::Noise::new(5);
        let mut f = Ukf::new(&cfg());
        f.schedule_command(0, 0.2, 0.0);
        let (mut err_est, mut err_meas) = (0.0, 0.0);
        for k in 0..200u64 {
            let t = k * S / 10;
            let truth = pose(0.2 * t as f64 * 1e-9, 0.0, 0.0);
            let n = noise.normals3(crate::sim::noise::DrawKey {
                stream: crate::sim::noise::Stream::CameraNoise,
                robot: 1,
                channel: 1,
                instant: t,
            });
            let z = pose(truth.x + 0.01 * n[0], truth.y + 0.01 * n[1], 0.02 * n[2]);
            if let Folded::Corrected(e) = f.fold(t, z) {
                if k > 20 {
                    err_est += (e.mean.x - truth.x) * (e.mean.x - truth.x) + e.mean.y * e.mean.y;
                    err_meas += (z.x - truth.x) * (z.x - truth.x) + z.y * z.y;
                }
            }
        }
        assert!(err_est < 0.5 * err_meas, "estimate {err_est} vs measurements {err_meas}");
    }
}
