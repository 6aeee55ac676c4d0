//! The unscented Kalman filter of one robot's pose (x, y, θ) (§5.2).
//!
//! It predicts with the commands the Centre scheduled for the robot (each effective from
//! its instant t_k), corrects each measurement at its acquisition time, and folds in a
//! measurement that arrives out of order by re-running the corrections after it.
//! θ is averaged on the circle and its residuals are wrapped.

use crate::config::EstimatorConfig;
use crate::controller::angle::{sin_cos, wrap};
use crate::controller::control::ArcState;
use crate::controller::time::{secs, secs_between};
use formlog_schemas::Pose2D;
use nalgebra::{Matrix3, Vector3};
use std::cell::Cell;
use std::collections::VecDeque;

/// How many past corrections are kept to fold in a late measurement.
pub const HISTORY: usize = 32;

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

/// A command the robot follows from `at` on, with the rotation of its last-used piece
/// (the same pieces are predicted again at every decision; the cache spares the trig).
#[derive(Debug, Clone)]
struct Scheduled {
    at: u64,
    v: f64,
    omega: f64,
    /// (piece length ns, (sin, cos) of ω·dt).
    turn: Cell<Option<(u64, (f64, f64))>>,
}

impl Scheduled {
    fn turn(&self, dt_ns: u64) -> (f64, f64) {
        match self.turn.get() {
            Some((d, t)) if d == dt_ns => t,
            _ => {
                let t = sin_cos(self.omega * secs(dt_ns));
                self.turn.set(Some((dt_ns, t)));
                t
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

/// Sigma points of N(mean, cov) (zero covariance: all at the mean).
fn sigma_points(mean: &Vector3<f64>, cov: &Matrix3<f64>) -> [Vector3<f64>; 2 * N + 1] {
    let mut pts = [*mean; 2 * N + 1];
    if cov.iter().all(|v| *v == 0.0) {
        return pts;
    }
    let l = (cov * (N as f64 + LAMBDA)).cholesky().map(|c| c.l()).unwrap_or_else(Matrix3::zeros);
    for i in 0..N {
        let col = l.column(i).into_owned();
        pts[1 + i] = mean + col;
        pts[1 + N + i] = mean - col;
    }
    pts
}

fn weights() -> (f64, f64, f64) {
    let n = N as f64;
    let w0m = LAMBDA / (n + LAMBDA);
    // 1 − α² + β with α = 1.
    let w0c = w0m + BETA;
    let wi = 1.0 / (2.0 * (n + LAMBDA));
    (w0m, w0c, wi)
}

/// Weighted mean with θ averaged on the circle; relative to point 0 so that equal points
/// give exactly that point.
fn sigma_mean(pts: &[Vector3<f64>; 2 * N + 1]) -> Vector3<f64> {
    let (w0m, _, wi) = weights();
    let (mut dx, mut dy, mut s, mut c) = (0.0, 0.0, 0.0, 0.0);
    for (i, p) in pts.iter().enumerate() {
        let w = if i == 0 { w0m } else { wi };
        dx += w * (p[0] - pts[0][0]);
        dy += w * (p[1] - pts[0][1]);
        let (sp, cp) = sin_cos(wrap(p[2] - pts[0][2]));
        s += w * sp;
        c += w * cp;
    }
    let dth = if s == 0.0 { 0.0 } else { libm::atan2(s, c) };
    Vector3::new(pts[0][0] + dx, pts[0][1] + dy, wrap(pts[0][2] + dth))
}

fn residual(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(a[0] - b[0], a[1] - b[1], wrap(a[2] - b[2]))
}

fn sigma_cov(pts: &[Vector3<f64>; 2 * N + 1], mean: &Vector3<f64>) -> Matrix3<f64> {
    let (_, w0c, wi) = weights();
    let mut p = Matrix3::zeros();
    for (i, x) in pts.iter().enumerate() {
        let d = residual(x, mean);
        p += d * d.transpose() * if i == 0 { w0c } else { wi };
    }
    p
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
        }
    }

    /// Registers a command the robot will follow from `effective_at_ns` on.
    pub fn schedule_command(&mut self, effective_at_ns: u64, v: f64, omega: f64) {
        let at = self.commands.partition_point(|c| c.at <= effective_at_ns);
        self.commands.insert(at, Scheduled { at: effective_at_ns, v, omega, turn: Cell::new(None) });
    }

    /// Propagates an estimate to `t_ns` through the scheduled commands: the sigma points
    /// ride the exact arcs of every constant-command piece, and the process noise of the
    /// whole interval is added once.
    fn predict(&self, from: &Estimate, t_ns: u64) -> Estimate {
        if t_ns <= from.t_ns {
            return *from;
        }
        let mean = to_vec(from.mean);
        let mut pts = sigma_points(&mean, &from.cov);
        let mut arcs = pts.map(|p| ArcState::new(p[0], p[1], p[2]));
        let mut t = from.t_ns;
        // Commands [..next] are in effect at t.
        let mut next = self.commands.partition_point(|c| c.at <= t);
        while t < t_ns {
            let until = self.commands.get(next).map_or(t_ns, |c| c.at.min(t_ns));
            // Before the first command the robot is at rest.
            if let Some(c) = next.checked_sub(1).map(|i| &self.commands[i]) {
                let dt = secs(until - t);
                let turn = c.turn(until - t);
                for a in &mut arcs {
                    a.step(c.v, c.omega, dt, turn);
                }
            }
            t = until;
            next += 1;
        }
        for (p, a) in pts.iter_mut().zip(&arcs) {
            *p = Vector3::new(a.x, a.y, wrap(a.theta));
        }
        let dt = secs_between(from.t_ns, t_ns);
        let m = sigma_mean(&pts);
        let cov = sigma_cov(&pts, &m) + self.q * dt;
        let (cov, repaired) = repair_covariance(cov, self.r + self.q * dt);
        Estimate { t_ns, mean: to_pose(&m), cov, fallback: from.fallback || repaired }
    }

    fn correct(&self, prior: &Estimate, z: Pose2D) -> Estimate {
        if self.exact {
            return Estimate { t_ns: prior.t_ns, mean: z, cov: Matrix3::zeros(), fallback: false };
        }
        let mean = to_vec(prior.mean);
        let pts = sigma_points(&mean, &prior.cov);
        // Measurement model: the camera measures the pose itself.
        let z_mean = sigma_mean(&pts);
        let (_, w0c, wi) = weights();
        let mut s = self.r;
        let mut cxz = Matrix3::zeros();
        for (i, p) in pts.iter().enumerate() {
            let w = if i == 0 { w0c } else { wi };
            let dz = residual(p, &z_mean);
            let dx = residual(p, &mean);
            s += dz * dz.transpose() * w;
            cxz += dx * dz.transpose() * w;
        }
        let Some(s_inv) = s.try_inverse() else {
            return Estimate { t_ns: prior.t_ns, mean: z, cov: self.r, fallback: true };
        };
        let k = cxz * s_inv;
        let innovation = residual(&to_vec(z), &z_mean);
        let m = mean + k * innovation;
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
        // Undo the corrections after the late measurement, then redo them in order.
        let redo: Vec<(Estimate, Pose2D)> = self.history.drain(at..).collect();
        let out = self.fold_after_last(acquired_ns, z);
        for (e, zr) in redo {
            self.fold_after_last(e.t_ns, zr);
        }
        while self.history.len() > HISTORY {
            self.history.pop_front();
        }
        if let Some((oldest, _)) = self.history.front() {
            // Keep the command in effect at the oldest kept estimate and every later one.
            let keep_from = self.commands.partition_point(|c| c.at <= oldest.t_ns).saturating_sub(1);
            self.commands.drain(..keep_from);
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
                    err_est += (e.mean.x - truth.x).powi(2) + e.mean.y.powi(2);
                    err_meas += (z.x - truth.x).powi(2) + z.y.powi(2);
                }
            }
        }
        assert!(err_est < 0.5 * err_meas, "estimate {err_est} vs measurements {err_meas}");
    }
}
