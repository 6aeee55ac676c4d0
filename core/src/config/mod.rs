//! Scenario configuration: the parameters of a run and their validation. A validated
//! [`Config`] is all a run needs. Reading it from TOML (files, built-ins, `--set`) is
//! [`scenario`]'s job, so the controller layer needs no TOML parser.

#[cfg(feature = "tools")]
mod scenario;
#[cfg(feature = "tools")]
pub use scenario::*;

use crate::controller::time::ns_from_secs;
use serde::{Deserialize, Serialize};

/// A configuration that cannot be used, with what is allowed. Displays as one line:
/// `<source>: <key>: <problem>`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}: {detail}")]
pub struct ConfigError {
    /// The file, built-in scenario or `--set` argument the problem is in.
    pub source_name: String,
    /// What is wrong and what is allowed.
    pub detail: String,
}

/// A whole scenario (one TOML file).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Scenario name, shown in reports and recorded in the log.
    pub name: String,
    /// Run length and grid.
    pub run: RunConfig,
    /// Controller gains and trigger parameters.
    pub controller: ControllerConfig,
    /// Maximum delays the Centre compensates (§5.1); the world draws actual delays within them.
    pub delays: DelayConfig,
    /// The virtual leader's path.
    pub path: PathConfig,
    /// The robots: initial poses and their slots in the formation.
    pub robots: Vec<RobotConfig>,
    /// The camera network: one rectangle of view per camera.
    pub cameras: Vec<CameraConfig>,
    /// The simulated world: robot dynamics, sensing noise, wireless channel.
    pub world: WorldConfig,
    /// The UKF's noise model.
    pub estimator: EstimatorConfig,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Run length, s (a multiple of `delta`).
    pub duration: f64,
    /// The time grid Δ, s: the periodic control period and the resolution of STC instants.
    pub delta: f64,
    /// Seed of every random draw of the run (noise, delays, losses).
    pub seed: u64,
}

/// `[controller]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// K_v of (5)–(8), 1/s, > 0.
    pub kv: f64,
    /// K_ω of (6), > 0.
    pub kw: f64,
    /// Lyapunov threshold V0 of (26); decentralized uses V0/N (27). > 0.
    pub v0: f64,
    /// Minimum inter-update time t_min, s (on the Δ grid, ≥ Δ).
    pub t_min: f64,
    /// Maximum open-loop time t_max, s (on the Δ grid, ≥ t_min).
    pub t_max: f64,
}

/// `[delays]`: maxima, each on the Δ grid (the Centre schedules on the grid).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DelayConfig {
    /// τ_s: maximum acquisition + processing time of a camera, s.
    pub tau_s: f64,
    /// τ_t: maximum wireless delay of one message, s.
    pub tau_t: f64,
    /// τ_c: the Centre's computing time, s.
    pub tau_c: f64,
    /// τ_r: the robots' dominant time constant the command is applied ahead by, s.
    pub tau_r: f64,
}

/// `[path]`: the virtual leader drives `segments` at constant `speed`, repeating them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PathConfig {
    /// Leader speed v_L, m/s, > 0.
    pub speed: f64,
    /// Leader pose at t = 0, [x m, y m, θ rad].
    pub start: [f64; 3],
    /// Arcs of constant curvature, driven in order, then again from the first.
    pub segments: Vec<SegmentConfig>,
}

/// One `[[path.segments]]`: an arc of constant curvature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentConfig {
    /// Arc length, m, > 0.
    pub length: f64,
    /// Curvature κ, 1/m (positive: left turn); ω_L = v_L·κ.
    pub curvature: f64,
}

/// One `[[robots]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// Initial pose F_n, [x m, y m, θ rad].
    pub initial: [f64; 3],
    /// Distance behind the leader along its path, m (R1: d_L1 = 1).
    pub behind: f64,
    /// Lateral offset from the leader's track, m, positive to the left (R2: +0.4, R3: −0.4).
    pub lateral: f64,
}

/// One `[[cameras]]`: the rectangle of the arena the camera sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Lower x bound of the view, m.
    pub x_min: f64,
    /// Upper x bound of the view, m.
    pub x_max: f64,
    /// Lower y bound of the view, m.
    pub y_min: f64,
    /// Upper y bound of the view, m.
    pub y_max: f64,
}

impl CameraConfig {
    /// True when the point is inside the view.
    pub fn sees(&self, x: f64, y: f64) -> bool {
        x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max
    }
}

/// `[world]`: what the simulated world does within the configured maxima.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    /// Time constant of the robots' first-order velocity servo, s (0: kinematic robots).
    pub servo_tau: f64,
    /// Minimum camera acquisition + processing time, s; actual is uniform in [min, τ_s].
    pub sensor_delay_min: f64,
    /// Minimum wireless delay, s; actual is uniform in [min, τ_t].
    pub network_delay_min: f64,
    /// Probability that a wireless message is lost, in [0, 1).
    pub loss: f64,
    /// Standard deviation of camera position noise, m.
    pub noise_xy: f64,
    /// Standard deviation of camera heading noise, rad.
    pub noise_theta: f64,
}

/// `[estimator]`: the UKF's model of the noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Process noise density of x and y, m²/s.
    pub q_xy: f64,
    /// Process noise density of θ, rad²/s.
    pub q_theta: f64,
    /// Measurement noise standard deviation of x and y, m (0: exact measurements).
    pub r_xy: f64,
    /// Measurement noise standard deviation of θ, rad (0: exact measurements).
    pub r_theta: f64,
}

/// The dotted path of the first null in a JSON value.
fn first_null(v: &serde_json::Value, at: &str) -> Option<String> {
    let join = |k: &str| if at.is_empty() { k.to_string() } else { format!("{at}.{k}") };
    match v {
        serde_json::Value::Null => Some(at.to_string()),
        serde_json::Value::Object(m) => m.iter().find_map(|(k, v)| first_null(v, &join(k))),
        serde_json::Value::Array(a) => {
            a.iter().enumerate().find_map(|(i, v)| first_null(v, &join(&i.to_string())))
        }
        _ => None,
    }
}

/// The longest distance a robot may follow behind the leader, m.
const MAX_BEHIND_M: f64 = 1000.0;

/// A duration in seconds converted to ns and checked to be on the Δ grid.
fn grid_ns(key: &str, secs: f64, delta_ns: u64) -> Result<u64, String> {
    let ns = ns_from_secs(secs).ok_or_else(|| format!("{key}: must be a time in seconds ≥ 0, got {secs}"))?;
    if ns % delta_ns != 0 {
        return Err(format!(
            "{key}: {secs} s is off the Δ grid; allowed are multiples of run.delta = {} s",
            delta_ns as f64 * 1e-9
        ));
    }
    Ok(ns)
}

fn positive(key: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(format!("{key}: must be > 0, got {v}"))
    }
}

fn non_negative(key: &str, v: f64) -> Result<(), String> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(format!("{key}: must be ≥ 0, got {v}"))
    }
}

impl Config {
    /// Checks every constraint a run relies on; the error names the key and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        // Every number must be finite (JSON has no NaN: they serialize as null).
        if let Some(path) = first_null(&serde_json::to_value(self).expect("config serializes"), "") {
            return Err(format!("{path}: must be a finite number"));
        }
        positive("run.delta", self.run.delta)?;
        let delta = ns_from_secs(self.run.delta).filter(|d| *d > 0).ok_or("run.delta: must be > 0")?;
        let duration = grid_ns("run.duration", self.run.duration, delta)?;
        if duration == 0 {
            return Err("run.duration: must be > 0".into());
        }
        let c = &self.controller;
        positive("controller.kv", c.kv)?;
        positive("controller.kw", c.kw)?;
        positive("controller.v0", c.v0)?;
        let t_min = grid_ns("controller.t_min", c.t_min, delta)?;
        let t_max = grid_ns("controller.t_max", c.t_max, delta)?;
        if t_min < delta {
            return Err(format!(
                "controller.t_min: must be ≥ run.delta = {} s, got {}",
                self.run.delta, c.t_min
            ));
        }
        if t_min > t_max {
            return Err(format!(
                "controller.t_min ({}) > controller.t_max ({}); t_min must be ≤ t_max",
                c.t_min, c.t_max
            ));
        }
        let d = &self.delays;
        for (k, v) in [
            ("delays.tau_s", d.tau_s),
            ("delays.tau_t", d.tau_t),
            ("delays.tau_c", d.tau_c),
            ("delays.tau_r", d.tau_r),
        ] {
            grid_ns(k, v, delta)?;
        }
        positive("path.speed", self.path.speed)?;
        if self.path.segments.is_empty() {
            return Err("path.segments: the path is empty; give at least one [[path.segments]]".into());
        }
        if self.robots.is_empty() {
            return Err("robots: no robots; give at least one [[robots]]".into());
        }
        let max_lateral = self.robots.iter().map(|r| r.lateral.abs()).fold(0.0, f64::max);
        for (i, s) in self.path.segments.iter().enumerate() {
            positive(&format!("path.segments.{i}.length"), s.length)?;
            if !s.curvature.is_finite() || s.curvature.abs() * max_lateral >= 1.0 {
                return Err(format!(
                    "path.segments.{i}.curvature: |κ| = {} makes a track at {max_lateral} m lateral infeasible; |κ| must be < {}",
                    s.curvature.abs(),
                    1.0 / max_lateral
                ));
            }
        }
        for (i, r) in self.robots.iter().enumerate() {
            non_negative(&format!("robots.{i}.behind"), r.behind)?;
            if r.behind > MAX_BEHIND_M {
                return Err(format!("robots.{i}.behind: at most {MAX_BEHIND_M} m, got {}", r.behind));
            }
            if r.initial.iter().any(|v| !v.is_finite()) {
                return Err(format!("robots.{i}.initial: must be finite [x, y, theta]"));
            }
            if !self.cameras.iter().any(|cam| cam.sees(r.initial[0], r.initial[1])) {
                return Err(format!(
                    "robots.{i}.initial: ({}, {}) is outside every camera's view; robots must start where a camera sees them",
                    r.initial[0], r.initial[1]
                ));
            }
        }
        if self.cameras.is_empty() {
            return Err("cameras: no cameras; give at least one [[cameras]]".into());
        }
        for (i, cam) in self.cameras.iter().enumerate() {
            if !(cam.x_min < cam.x_max && cam.y_min < cam.y_max) {
                return Err(format!("cameras.{i}: the view must have x_min < x_max and y_min < y_max"));
            }
        }
        let w = &self.world;
        non_negative("world.servo_tau", w.servo_tau)?;
        non_negative("world.noise_xy", w.noise_xy)?;
        non_negative("world.noise_theta", w.noise_theta)?;
        if !(w.sensor_delay_min >= 0.0 && w.sensor_delay_min <= d.tau_s) {
            return Err(format!(
                "world.sensor_delay_min: must be in [0, delays.tau_s = {}], got {}",
                d.tau_s, w.sensor_delay_min
            ));
        }
        if !(w.network_delay_min >= 0.0 && w.network_delay_min <= d.tau_t) {
            return Err(format!(
                "world.network_delay_min: must be in [0, delays.tau_t = {}], got {}",
                d.tau_t, w.network_delay_min
            ));
        }
        if !(w.loss >= 0.0 && w.loss < 1.0) {
            return Err(format!("world.loss: must be a probability in [0, 1), got {}", w.loss));
        }
        let e = &self.estimator;
        for (k, v) in [
            ("estimator.q_xy", e.q_xy),
            ("estimator.q_theta", e.q_theta),
            ("estimator.r_xy", e.r_xy),
            ("estimator.r_theta", e.r_theta),
        ] {
            non_negative(k, v)?;
        }
        Ok(())
    }

    /// The grid Δ, ns.
    pub fn delta_ns(&self) -> u64 {
        self.ns(self.run.delta)
    }
    /// The run length, ns.
    pub fn duration_ns(&self) -> u64 {
        self.ns(self.run.duration)
    }
    /// A validated time in seconds, as ns.
    pub fn ns(&self, secs: f64) -> u64 {
        ns_from_secs(secs).expect("validated config time")
    }
}
