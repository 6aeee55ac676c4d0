//! The robots' velocity servo and actuator gain from their motion: the world's own robot
//! model ([`Devices`]) driven by every recorded command at the instant the robot says it
//! applied it, the time constant and the gain chosen to bring the paths nearest the
//! measured positions (least squares after a rigid alignment per robot, the two searched
//! in turn; each interval by the profile of the sum of squares with the other held).

use super::evidence::Evidence;
use crate::analysis::stats::{profile_interval, CHI2_1_95};
use crate::config::Config;
use crate::sim::devices::Devices;

/// The time constants searched, s: from a servo far faster than any sample to one slower
/// than any wheel-speed loop.
const TAU_RANGE: (f64, f64) = (0.002, 2.0);

/// The gains searched: half to one and a half times the command.
pub const GAIN_RANGE: (f64, f64) = (0.5, 1.5);

/// Rounds of the search in turn (τ, then the gain), before a last search of τ.
const ROUNDS: usize = 2;

/// The servo fit: τ with its 95 % interval, and how well the path fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoFit {
    /// The time constant, s.
    pub tau: f64,
    /// Its 95 % interval (χ²₁ profile of the sum of squares): an end at the search range's
    /// edge means the data do not bound it.
    pub interval: (f64, f64),
    /// The actuator gain.
    pub gain: f64,
    /// Its 95 % interval, τ held at its fit.
    pub gain_interval: (f64, f64),
    /// Mean squared position residual per coordinate over the noise variance: about 1
    /// when the model fits, far above when it does not (3 of each robot's degrees of
    /// freedom go to the alignment, a negligible share of hundreds of samples).
    pub residual_ratio: f64,
    /// Measured positions compared.
    pub samples: usize,
}

/// One thing that happens to the replayed robots, in time order.
#[derive(Debug, Clone, Copy)]
enum Event {
    Apply { robot: usize, v: f64, omega: f64 },
    Sample { robot: usize, x: f64, y: f64 },
}

/// Fits τ for `cfg`'s robots (initial poses already fitted) to the evidence, the position
/// noise being `sigma_xy`; `None` without a command and a measurement after it.
pub fn fit(cfg: &Config, e: &Evidence, sigma_xy: f64) -> Option<ServoFit> {
    let events = events(e);
    let samples = events.iter().filter(|(_, ev)| matches!(ev, Event::Sample { .. })).count();
    if samples == 0 || !events.iter().any(|(_, ev)| matches!(ev, Event::Apply { .. })) {
        return None;
    }
    let (lo, hi) = (libm::log(TAU_RANGE.0), libm::log(TAU_RANGE.1));
    let mut gain = 1.0;
    let mut log_tau: f64;
    for _ in 0..ROUNDS {
        log_tau = golden_minimum(&|t| path_cost(cfg, &events, libm::exp(t), gain), (lo, hi), TAU_TOLERANCE);
        let by_gain = |g| path_cost(cfg, &events, libm::exp(log_tau), g);
        gain = golden_minimum(&by_gain, GAIN_RANGE, GAIN_TOLERANCE);
    }
    // τ last, at the final gain: each value then minimizes with the other held.
    log_tau = golden_minimum(&|t| path_cost(cfg, &events, libm::exp(t), gain), (lo, hi), TAU_TOLERANCE);
    let c_best = path_cost(cfg, &events, libm::exp(log_tau), gain);
    // Δ(cost)/σ² is χ²₁ near the optimum: its 95 % quantile bounds the 95 % interval.
    let limit = c_best + CHI2_1_95 * sigma_xy * sigma_xy;
    let by_tau = |t: f64| path_cost(cfg, &events, libm::exp(t), gain);
    let by_gain = |g: f64| path_cost(cfg, &events, libm::exp(log_tau), g);
    let log_interval = profile_interval(&by_tau, log_tau, (lo, hi), limit);
    Some(ServoFit {
        tau: libm::exp(log_tau),
        interval: (libm::exp(log_interval.0), libm::exp(log_interval.1)),
        gain,
        gain_interval: profile_interval(&by_gain, gain, GAIN_RANGE, limit),
        residual_ratio: c_best / (2.0 * samples as f64) / (sigma_xy * sigma_xy).max(f64::MIN_POSITIVE),
        samples,
    })
}

/// Every command applied (at the robot's own stamp when acknowledged, else when it was
/// to apply) and every measured position, in time order (an apply before a sample at one
/// instant, as the world orders them).
fn events(e: &Evidence) -> Vec<(u64, Event)> {
    let mut out = Vec::new();
    for (robot, commands) in e.commands.iter().enumerate() {
        for c in commands {
            let at = c.ack.as_ref().and_then(|a| a.applied_at_ns).unwrap_or(c.command.apply_at_ns);
            out.push((at, Event::Apply { robot, v: c.command.v, omega: c.command.omega }));
        }
    }
    for (robot, seen) in e.measurements.iter().enumerate() {
        for s in seen {
            let p = &s.measurement.pose;
            out.push((s.measurement.acquired_at_ns, Event::Sample { robot, x: p.x, y: p.y }));
        }
    }
    out.sort_by_key(|(t, ev)| (*t, matches!(ev, Event::Sample { .. })));
    out
}

/// The sum of squared position residuals of the paths driven with servo constant `tau`
/// and actuator gain `gain`,
/// each robot's path first moved rigidly onto its measurements. A unicycle's path from a
/// pose off by a rigid motion is the same path moved by it, so an error in the initial pose
/// (a heading off by 0.01 rad moves a 4 m path by 4 cm) costs nothing and cannot bend τ.
fn path_cost(cfg: &Config, events: &[(u64, Event)], tau: f64, gain: f64) -> f64 {
    let mut world = cfg.clone();
    world.world.servo_tau = tau;
    world.world.gain = Some(gain);
    let mut devices = Devices::new(&world);
    let mut pairs: Vec<Vec<([f64; 2], [f64; 2])>> = vec![Vec::new(); cfg.robots.len()];
    for &(t, ev) in events {
        devices.advance_to(t);
        match ev {
            Event::Apply { robot, v, omega } => devices.apply_command(robot, v, omega),
            Event::Sample { robot, x, y } => {
                let p = devices.robots()[robot].pose;
                pairs[robot].push(([p.x, p.y], [x, y]));
            }
        }
    }
    pairs.iter().map(|p| aligned_residual(p)).sum()
}

/// The residual sum of squares of `(replayed, measured)` points after the rigid motion
/// (rotation and translation) that best moves the replayed onto the measured (Kabsch).
fn aligned_residual(pairs: &[([f64; 2], [f64; 2])]) -> f64 {
    if pairs.is_empty() {
        return 0.0;
    }
    let n = pairs.len() as f64;
    let mean =
        |k: usize, c: usize| pairs.iter().map(|p| if k == 0 { p.0[c] } else { p.1[c] }).sum::<f64>() / n;
    let (p0, p1, q0, q1) = (mean(0, 0), mean(0, 1), mean(1, 0), mean(1, 1));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, q) in pairs {
        let (px, py, qx, qy) = (p[0] - p0, p[1] - p1, q[0] - q0, q[1] - q1);
        dot += px * qx + py * qy;
        cross += px * qy - py * qx;
    }
    let (sin, cos) = crate::controller::angle::sin_cos(libm::atan2(cross, dot));
    pairs
        .iter()
        .map(|(p, q)| {
            let (px, py) = (p[0] - p0, p[1] - p1);
            let (x, y) = (cos * px - sin * py + q0, sin * px + cos * py + q1);
            (x - q[0]) * (x - q[0]) + (y - q[1]) * (y - q[1])
        })
        .sum()
}

/// How finely τ (on its log scale: 0.1 %) and the gain are searched: well inside their
/// intervals (a few % of τ, a few 10⁻⁴ of the gain from a minute of periodic control).
const TAU_TOLERANCE: f64 = 1e-3;
const GAIN_TOLERANCE: f64 = 1e-5;

/// The minimum of a unimodal `f` on [a, b] by golden-section search, to `tolerance`.
fn golden_minimum(f: &dyn Fn(f64) -> f64, (mut a, mut b): (f64, f64), tolerance: f64) -> f64 {
    let r = (libm::sqrt(5.0) - 1.0) / 2.0;
    let (mut c, mut d) = (b - r * (b - a), a + r * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    while (b - a).abs() > tolerance {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - r * (b - a);
            fc = f(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + r * (b - a);
            fd = f(d);
        }
    }
    (a + b) / 2.0
}
