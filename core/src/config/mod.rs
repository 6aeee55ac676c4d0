//! Scenario configuration: the parameters of a run and their validation. A validated
//! [`Config`] is all a run needs. Reading it from TOML (files, built-ins, `--set`) is
//! [`scenario`]'s job, so the controller layer needs no TOML parser.

pub(crate) mod field;
pub(crate) mod ros2_field;
pub use field::{
    camera_name, robot_name, ClockPolicy, CommandType, FieldConfig, FieldDevice, PoseSource, Ros2Field,
    Ros2Robot, TransportKind,
};
pub mod empirical;
pub mod limits;
mod safety;
pub use safety::{SafetyConfig, ARENA_MARGIN_M, DEFAULT_INNOVATION_GATE, P3DX_OMEGA_MAX, P3DX_V_MAX};
#[cfg(feature = "tools")]
mod scenario;
#[cfg(feature = "tools")]
pub use scenario::*;

use crate::time::{ns_from_secs, ns_saturating};
use limits::*;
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
    /// The robots' limits, the arena and the innovation gate (defaults: the paper's lab).
    #[serde(default)]
    pub safety: SafetyConfig,
    /// The devices of a live capture; absent in a simulation-only scenario.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<field::FieldConfig>,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// Run length, s (a multiple of `delta`).
    pub duration: f64,
    /// The time grid Δ, s: the periodic control period and the resolution of STC instants.
    pub delta: f64,
    /// Seed of every random draw of the run (noise, delays, losses). Any u64: TOML
    /// integers stop at 2^63 − 1, so larger seeds are written as a decimal string.
    #[serde(with = "seed")]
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
    /// What the robots drive at per unit of command (both v and ω): 0.9 for worn wheels
    /// or a wrong wheel radius; absent: 1, the command exactly.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gain: Option<f64>,
    /// Minimum camera acquisition + processing time, s; actual is uniform in [min, max].
    pub sensor_delay_min: f64,
    /// Maximum camera acquisition + processing time, s; absent: τ_s, the Centre's bound
    /// (a calibrated world says what the lab's cameras did, which may exceed it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_delay_max: Option<f64>,
    /// Minimum wireless delay, s; actual is uniform in [min, max].
    pub network_delay_min: f64,
    /// Maximum wireless delay, s; absent: τ_t.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network_delay_max: Option<f64>,
    /// Probability that a wireless message is lost, in [0, 1), each way: what
    /// `uplink_loss` and `downlink_loss` are when absent.
    pub loss: f64,
    /// Probability that a message to the Centre (a measurement; in an emulated world also
    /// a device's hello, pong or ack) is lost, in [0, 1); absent: `loss`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uplink_loss: Option<f64>,
    /// Probability that a message from the Centre (a request, a command) is lost, in
    /// [0, 1); absent: `loss`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub downlink_loss: Option<f64>,
    /// Standard deviation of camera position noise, m.
    pub noise_xy: f64,
    /// Standard deviation of camera heading noise, rad.
    pub noise_theta: f64,
    /// Samples a field recording showed, drawn instead of the noise and delay
    /// distributions above (`--noise empirical`). Never in a scenario file: a resimulation
    /// sets it from the calibrated recording, whose provenance names it.
    #[serde(skip)]
    pub empirical: Option<std::sync::Arc<empirical::Empirical>>,
}

impl WorldConfig {
    /// The probability that a message to the Centre is lost: `uplink_loss`, else `loss`.
    pub fn uplink_loss(&self) -> f64 {
        self.uplink_loss.unwrap_or(self.loss)
    }

    /// The probability that a message from the Centre is lost: `downlink_loss`, else `loss`.
    pub fn downlink_loss(&self) -> f64 {
        self.downlink_loss.unwrap_or(self.loss)
    }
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

/// A value that breaks a constraint: the dotted key and what is allowed. Displays as
/// `<key>: <problem>` (the problem alone when it concerns the whole scenario).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct Invalid {
    /// The dotted key, e.g. `run.duration` or `robots.0.initial`.
    pub key: String,
    /// What is wrong and what is allowed.
    pub problem: String,
}

impl std::fmt::Display for Invalid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}", self.problem)
        } else {
            write!(f, "{}: {}", self.key, self.problem)
        }
    }
}

/// A number as a person would write it: `1e9`, not `1000000000`.
fn num(v: f64) -> String {
    if v == 0.0 || (1e-4..1e7).contains(&v.abs()) || !v.is_finite() {
        v.to_string()
    } else {
        format!("{v:e}")
    }
}

fn bad(key: &str, problem: impl Into<String>) -> Invalid {
    Invalid { key: key.to_string(), problem: problem.into() }
}

/// A duration in seconds converted to ns and checked to be on the Δ grid.
fn grid_ns(key: &str, secs: f64, delta_ns: u64) -> Result<u64, Invalid> {
    let ns = ns_from_secs(secs)
        .ok_or_else(|| bad(key, format!("must be a time in seconds ≥ 0, got {}", num(secs))))?;
    if ns % delta_ns != 0 {
        return Err(bad(
            key,
            format!(
                "{secs} s is off the Δ grid; allowed are multiples of run.delta = {} s",
                delta_ns as f64 * 1e-9
            ),
        ));
    }
    Ok(ns)
}

/// `v` in (0, max]; `limit` names the limit in the message.
fn positive(key: &str, v: f64, max: f64, limit: &str) -> Result<(), Invalid> {
    if !(v.is_finite() && v > 0.0) {
        return Err(bad(key, format!("must be > 0, got {}", num(v))));
    }
    at_most(key, v, max, limit)
}

/// `v` in [0, max].
fn non_negative(key: &str, v: f64, max: f64, limit: &str) -> Result<(), Invalid> {
    if !(v.is_finite() && v >= 0.0) {
        return Err(bad(key, format!("must be ≥ 0, got {}", num(v))));
    }
    at_most(key, v, max, limit)
}

/// A delay range `{prefix}_min` ≤ `{prefix}_max` (default: the Centre's bound `tau`), both
/// within [0, MAX_DELAY_S]; without a max the min must not exceed the bound.
fn delay_range(prefix: &str, min: f64, max: Option<f64>, (tau_key, tau): (&str, f64)) -> Result<(), Invalid> {
    let (min_key, max_key) = (format!("{prefix}_min"), format!("{prefix}_max"));
    non_negative(&min_key, min, MAX_DELAY_S, "s (the delay limit)")?;
    match max {
        Some(max) => {
            non_negative(&max_key, max, MAX_DELAY_S, "s (the delay limit)")?;
            if min > max {
                return Err(bad(&min_key, format!("must be ≤ {max_key} = {}, got {}", num(max), num(min))));
            }
        }
        None if min > tau => {
            return Err(bad(&min_key, format!("must be in [0, {tau_key} = {}], got {}", num(tau), num(min))));
        }
        None => {}
    }
    Ok(())
}

/// |v| ≤ max.
fn bounded(key: &str, v: f64, max: f64, limit: &str) -> Result<(), Invalid> {
    if !(v.is_finite() && v.abs() <= max) {
        return Err(bad(key, format!("must be within ±{} {limit}, got {}", num(max), num(v))));
    }
    Ok(())
}

fn at_most(key: &str, v: f64, max: f64, limit: &str) -> Result<(), Invalid> {
    if v > max {
        return Err(bad(key, format!("must be at most {} {limit}, got {}", num(max), num(v))));
    }
    Ok(())
}

/// At most `max` entries in a list.
fn count(key: &str, n: usize, max: usize, what: &str) -> Result<(), Invalid> {
    if n > max {
        return Err(bad(key, format!("{n} {what}; at most {max} (the {what} limit)")));
    }
    Ok(())
}

/// A pose [x, y, θ] within the arena and the angle bound.
fn pose(key: &str, p: &[f64; 3]) -> Result<(), Invalid> {
    bounded(&format!("{key}.0"), p[0], MAX_COORD_M, "m (the arena limit)")?;
    bounded(&format!("{key}.1"), p[1], MAX_COORD_M, "m (the arena limit)")?;
    bounded(&format!("{key}.2"), p[2], MAX_ANGLE_RAD, "rad (the heading limit)")
}

impl Config {
    /// Checks every constraint a run relies on, and the limits of [`limits`]; the error
    /// names the key and says what is allowed. (Values of a type of their own, the
    /// `[field]` addresses, are parsed when the scenario is read, so they are valid here.)
    pub fn validate(&self) -> Result<(), Invalid> {
        // Every number must be finite (JSON has no NaN: they serialize as null).
        if let Some(path) = first_null(&serde_json::to_value(self).expect("config serializes"), "") {
            return Err(bad(&path, "must be a finite number"));
        }
        let delta = self.check_grid()?;
        self.check_controller(delta)?;
        self.check_path()?;
        self.check_robots()?;
        self.check_world()?;
        self.safety.check()?;
        match &self.field {
            Some(f) => f.check(self.cameras.len(), self.robots.len()),
            None => Ok(()),
        }
    }

    /// run.*: Δ, the duration and the size of the grid; returns Δ in ns.
    fn check_grid(&self) -> Result<u64, Invalid> {
        positive("run.delta", self.run.delta, f64::MAX, "")?;
        if self.run.delta < MIN_DELTA_S {
            return Err(bad(
                "run.delta",
                format!("must be at least {MIN_DELTA_S} s (the finest grid), got {}", num(self.run.delta)),
            ));
        }
        positive("run.duration", self.run.duration, MAX_DURATION_S, "s (the run length limit)")?;
        let delta =
            ns_from_secs(self.run.delta).filter(|d| *d > 0).ok_or_else(|| bad("run.delta", "must be > 0"))?;
        let duration = grid_ns("run.duration", self.run.duration, delta)?;
        let ticks = duration / delta;
        if ticks > MAX_TICKS {
            return Err(bad(
                "run.duration",
                format!(
                    "{} s at run.delta = {} s is {ticks} grid instants; at most {MAX_TICKS} \
                        (the grid size limit)",
                    self.run.duration, self.run.delta
                ),
            ));
        }
        count("robots", self.robots.len(), MAX_ROBOTS, "robots")?;
        let robot_ticks = ticks * self.robots.len() as u64;
        if robot_ticks > MAX_ROBOT_TICKS {
            return Err(bad(
                "run.duration",
                format!(
                    "{} robots × {ticks} grid instants = {robot_ticks}; at most \
                        {MAX_ROBOT_TICKS} robot-instants (the run size limit)",
                    self.robots.len()
                ),
            ));
        }
        Ok(delta)
    }

    fn check_controller(&self, delta: u64) -> Result<(), Invalid> {
        let c = &self.controller;
        positive("controller.kv", c.kv, MAX_GAIN, "1/s (the gain limit)")?;
        positive("controller.kw", c.kw, MAX_GAIN, "(the gain limit)")?;
        positive("controller.v0", c.v0, MAX_V0, "(the threshold limit)")?;
        let t_min = grid_ns("controller.t_min", c.t_min, delta)?;
        let t_max = grid_ns("controller.t_max", c.t_max, delta)?;
        if t_min < delta {
            return Err(bad(
                "controller.t_min",
                format!("must be ≥ run.delta = {} s, got {}", self.run.delta, c.t_min),
            ));
        }
        if t_min > t_max {
            return Err(bad(
                "controller.t_min",
                format!("{} > controller.t_max ({}); t_min must be ≤ t_max", c.t_min, c.t_max),
            ));
        }
        let d = &self.delays;
        for (k, v) in [
            ("delays.tau_s", d.tau_s),
            ("delays.tau_t", d.tau_t),
            ("delays.tau_c", d.tau_c),
            ("delays.tau_r", d.tau_r),
        ] {
            non_negative(k, v, MAX_DELAY_S, "s (the delay limit)")?;
            grid_ns(k, v, delta)?;
        }
        Ok(())
    }

    fn check_path(&self) -> Result<(), Invalid> {
        positive("path.speed", self.path.speed, MAX_SPEED_M_S, "m/s (the speed limit)")?;
        pose("path.start", &self.path.start)?;
        if self.path.segments.is_empty() {
            return Err(bad("path.segments", "the path is empty; give at least one [[path.segments]]"));
        }
        count("path.segments", self.path.segments.len(), MAX_SEGMENTS, "segments")?;
        let max_lateral = self.robots.iter().map(|r| r.lateral.abs()).fold(0.0, f64::max);
        for (i, s) in self.path.segments.iter().enumerate() {
            let key = format!("path.segments.{i}");
            positive(&format!("{key}.length"), s.length, MAX_SEGMENT_M, "m (the arena limit)")?;
            let k = format!("{key}.curvature");
            bounded(&k, s.curvature, MAX_CURVATURE, "1/m (the curvature limit)")?;
            if s.curvature.abs() * max_lateral >= 1.0 {
                return Err(bad(
                    &k,
                    format!(
                        "|κ| = {} makes a track at {max_lateral} m lateral infeasible; |κ| must be < {}",
                        s.curvature.abs(),
                        1.0 / max_lateral
                    ),
                ));
            }
        }
        Ok(())
    }

    fn check_robots(&self) -> Result<(), Invalid> {
        if self.robots.is_empty() {
            return Err(bad("robots", "no robots; give at least one [[robots]]"));
        }
        if self.cameras.is_empty() {
            return Err(bad("cameras", "no cameras; give at least one [[cameras]]"));
        }
        count("cameras", self.cameras.len(), MAX_CAMERAS, "cameras")?;
        for (i, cam) in self.cameras.iter().enumerate() {
            let key = format!("cameras.{i}");
            for (k, v) in
                [("x_min", cam.x_min), ("x_max", cam.x_max), ("y_min", cam.y_min), ("y_max", cam.y_max)]
            {
                bounded(&format!("{key}.{k}"), v, MAX_COORD_M, "m (the arena limit)")?;
            }
            if !(cam.x_min < cam.x_max && cam.y_min < cam.y_max) {
                return Err(bad(&key, "the view must have x_min < x_max and y_min < y_max"));
            }
        }
        for (i, r) in self.robots.iter().enumerate() {
            let key = format!("robots.{i}");
            non_negative(&format!("{key}.behind"), r.behind, MAX_BEHIND_M, "m (the following limit)")?;
            bounded(&format!("{key}.lateral"), r.lateral, MAX_LATERAL_M, "m (the offset limit)")?;
            pose(&format!("{key}.initial"), &r.initial)?;
            if !self.cameras.iter().any(|cam| cam.sees(r.initial[0], r.initial[1])) {
                return Err(bad(
                    &format!("{key}.initial"),
                    format!(
                        "({}, {}) is outside every camera's view; robots must start where a camera sees them",
                        r.initial[0], r.initial[1]
                    ),
                ));
            }
        }
        Ok(())
    }

    fn check_world(&self) -> Result<(), Invalid> {
        let (w, d) = (&self.world, &self.delays);
        non_negative("world.servo_tau", w.servo_tau, MAX_DELAY_S, "s (the delay limit)")?;
        if let Some(g) = w.gain {
            if !(g.is_finite() && g > 0.0 && g <= MAX_ACTUATOR_GAIN) {
                let limit = format!("must be in (0, {MAX_ACTUATOR_GAIN}], got {}", num(g));
                return Err(bad("world.gain", limit));
            }
        }
        non_negative("world.noise_xy", w.noise_xy, MAX_NOISE_XY_M, "m (the noise limit)")?;
        non_negative("world.noise_theta", w.noise_theta, MAX_NOISE_THETA_RAD, "rad (the noise limit)")?;
        delay_range("world.sensor_delay", w.sensor_delay_min, w.sensor_delay_max, ("delays.tau_s", d.tau_s))?;
        delay_range(
            "world.network_delay",
            w.network_delay_min,
            w.network_delay_max,
            ("delays.tau_t", d.tau_t),
        )?;
        for (key, p) in [
            ("world.loss", Some(w.loss)),
            ("world.uplink_loss", w.uplink_loss),
            ("world.downlink_loss", w.downlink_loss),
        ] {
            if let Some(p) = p.filter(|p| !(*p >= 0.0 && *p < 1.0)) {
                return Err(bad(key, format!("must be a probability in [0, 1), got {p}")));
            }
        }
        let e = &self.estimator;
        for (k, v) in [
            ("estimator.q_xy", e.q_xy),
            ("estimator.q_theta", e.q_theta),
            ("estimator.r_xy", e.r_xy),
            ("estimator.r_theta", e.r_theta),
        ] {
            non_negative(k, v, MAX_ESTIMATOR_NOISE, "(the estimator noise limit)")?;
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
    /// Robots × grid instants: the size of one run (see [`limits::MAX_ROBOT_TICKS`]).
    pub fn robot_ticks(&self) -> u64 {
        self.duration_ns() / self.delta_ns() * self.robots.len() as u64
    }
    /// A time in seconds, as ns: exact for a validated configuration's times; one built by
    /// hand that [`Config::validate`] would refuse gets saturated values (negative and NaN
    /// times are 0), never a panic.
    pub fn ns(&self, secs: f64) -> u64 {
        ns_saturating(secs)
    }
}

/// `run.seed` as any u64. TOML integers are i64, so a seed above `i64::MAX` is written as
/// a decimal string; both forms are read back, in TOML and in JSON.
mod seed {
    use serde::de::{self, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(seed: &u64, s: S) -> Result<S::Ok, S::Error> {
        if i64::try_from(*seed).is_ok() {
            s.serialize_u64(*seed)
        } else {
            s.serialize_str(&seed.to_string())
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<u64, D::Error> {
        d.deserialize_any(SeedVisitor)
    }

    struct SeedVisitor;

    impl Visitor<'_> for SeedVisitor {
        type Value = u64;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "a whole number in 0..={}", u64::MAX)
        }
        fn visit_u64<E: de::Error>(self, v: u64) -> Result<u64, E> {
            Ok(v)
        }
        fn visit_i64<E: de::Error>(self, v: i64) -> Result<u64, E> {
            u64::try_from(v).map_err(|_| E::invalid_value(de::Unexpected::Signed(v), &self))
        }
        fn visit_str<E: de::Error>(self, v: &str) -> Result<u64, E> {
            v.trim().parse().map_err(|_| E::invalid_value(de::Unexpected::Str(v), &self))
        }
    }
}

#[cfg(all(test, feature = "tools"))]
mod tests {
    use super::*;

    #[test]
    fn times_of_a_configuration_built_by_hand_convert_without_panicking() {
        let mut cfg = load("paper-lab", &[]).unwrap();
        assert_eq!(cfg.ns(cfg.delays.tau_s), 70_000_000, "paper-lab's τ_s is 70 ms");
        cfg.delays.tau_s = -0.07;
        cfg.controller.t_min = f64::NAN;
        assert!(cfg.validate().is_err());
        assert_eq!((cfg.ns(cfg.delays.tau_s), cfg.ns(cfg.controller.t_min)), (0, 0));
    }

    #[test]
    fn validate_names_the_key_and_the_problem() {
        let lab = load("paper-lab", &[]).unwrap();
        assert_eq!(lab.validate(), Ok(()));
        let invalid = |edit: fn(&mut Config)| {
            let mut c = lab.clone();
            edit(&mut c);
            c.validate().unwrap_err()
        };
        let want = |key: &str, problem: &str| Invalid { key: key.into(), problem: problem.into() };
        assert_eq!(invalid(|c| c.controller.kv = -1.0), want("controller.kv", "must be > 0, got -1"));
        assert_eq!(
            invalid(|c| c.delays.tau_c = 0.015),
            want("delays.tau_c", "0.015 s is off the Δ grid; allowed are multiples of run.delta = 0.01 s")
        );
        assert_eq!(invalid(|c| c.world.loss = f64::NAN), want("world.loss", "must be a finite number"));
        let e = invalid(|c| c.controller.t_min = 6.0);
        assert_eq!(e.to_string(), "controller.t_min: 6 > controller.t_max (5); t_min must be ≤ t_max");
    }
}
