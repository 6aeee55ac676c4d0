//! `explain`: the chain behind one trigger decision of a recording, for one robot — the
//! decision, the measurements folded in since the robot's previous decision (with their ages),
//! the UKF estimate used, the control law (2)–(8) evaluated again on the logged state and
//! reference, the command with its delivery, and why the next update is when it is.
//!
//! Everything is recomputed with the controller's own functions (`control::errors`,
//! `control::control_law`, `trigger::predict_next`, `trigger::lyapunov_held`); nothing of the
//! math is written again here.

pub mod index;
pub mod why;

use crate::config::Config;
use crate::controller::centre::CentreParams;
use crate::controller::control::{control_law, errors, Gains};
use crate::controller::trajectory::Formation;
use crate::controller::trigger::HeldRobot;
use crate::recording::LogError;
use crate::time::secs;
use formlog_schemas::{Pose2D, ReferenceState, RobotId, TriggerDecision, UkfState, VelocityCommand};
use index::{Chain, Decisions, Handed, LoggedCommand, Want};
use serde::Serialize;
use std::path::{Path, PathBuf};
pub use why::WhyNext;

/// Which decision of a robot to explain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Select {
    /// The decision in force at this many seconds from the run's origin: the latest with
    /// t_k at or before it.
    At(f64),
    /// The robot's k-th decision, counted from 0 (k of t_k: 0 is the initial update).
    Index(usize),
}

/// A request that cannot be answered from the recording.
#[derive(Debug, thiserror::Error)]
pub enum ExplainError {
    /// The recording cannot be read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A robot the run does not have.
    #[error("{path}: --robot {robot}: the recording has robots 1–{robots}")]
    NoRobot {
        /// The recording.
        path: PathBuf,
        /// The robot asked for.
        robot: u32,
        /// How many robots the run has.
        robots: usize,
    },
    /// A time that is not a time of the recording.
    #[error("{path}: --at {at}: {why}")]
    BadTime {
        /// The recording.
        path: PathBuf,
        /// The time asked for, s.
        at: f64,
        /// What is allowed.
        why: String,
    },
    /// A decision index past the robot's last decision.
    #[error("{path}: --decision {k}: robot {robot} has {count} decisions \
        (0–{last})", last = count.saturating_sub(1))]
    NoDecision {
        /// The recording.
        path: PathBuf,
        /// The index asked for.
        k: usize,
        /// The robot.
        robot: u32,
        /// Its number of decisions.
        count: usize,
    },
    /// The recording lacks a message the decision must have caused (an incomplete file).
    #[error("{path}: the decision at t = {t} s has no {what}; the recording is incomplete")]
    Incomplete {
        /// The recording.
        path: PathBuf,
        /// t_k, s.
        t: f64,
        /// The missing message.
        what: String,
    },
}

/// A camera measurement folded into the robot's UKF since its previous decision.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FoldedMeasurement {
    /// The camera.
    pub camera_id: u32,
    /// The request it answers.
    pub request_id: u64,
    /// The update the request was for (none when the request is not in the recording).
    pub for_update_at_ns: Option<u64>,
    /// True when it was requested for this update (what `measured` counts).
    pub for_this_update: bool,
    /// When the camera acquired the pose, ns.
    pub acquired_at_ns: u64,
    /// When it reached the Centre, ns.
    pub arrived_at_ns: u64,
    /// t_k − acquired_at, s: how old the pose is at the update.
    pub age_at_t_k_s: f64,
    /// The measured pose.
    pub pose: Pose2D,
    /// The UKF correction it caused (none: older than the filter's history, dropped).
    pub correction: Option<UkfState>,
}

/// A measurement request for the update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Request {
    /// Its id.
    pub request_id: u64,
    /// When it left the Centre, ns.
    pub sent_at_ns: u64,
    /// When the cameras were to acquire, ns.
    pub acquire_at_ns: u64,
}

/// The control law evaluated again on the command's `state` and `reference`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Law {
    /// d (2), m.
    pub d: f64,
    /// α (3), rad.
    pub alpha: f64,
    /// e_Θ, rad.
    pub e_theta: f64,
    /// v_md (8), m/s.
    pub v_md: f64,
    /// Θ_md (7), rad.
    pub theta_md: f64,
    /// Θ̇_md, rad/s.
    pub theta_md_dot: f64,
    /// v (5), m/s.
    pub v: f64,
    /// ω (6), rad/s.
    pub omega: f64,
    /// True when (v, ω) equal the logged command bit for bit.
    pub equals_command: bool,
}

/// The control step of the decision for this robot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Control {
    /// The reference at t_k.
    pub reference: ReferenceState,
    /// The estimate the law was evaluated on (the nominal initial pose when held).
    pub state: Pose2D,
    /// True when the robot was held still (never measured): the law was not evaluated.
    pub hold: bool,
    /// The law's terms (none when held).
    pub law: Option<Law>,
}

/// The command as logged, with when it was sent, delivered or lost, and applied.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Command {
    /// Every field of the logged `formlog.VelocityCommand`.
    #[serde(flatten)]
    pub logged: VelocityCommand,
    /// When it left the Centre, ns.
    pub sent_at_ns: u64,
    /// True when the recording has the command's wireless delivery (simulation).
    pub delivery_recorded: bool,
    /// When it reached the robot, ns (none: lost, or not recorded).
    pub delivered_at_ns: Option<u64>,
    /// True when the wireless channel lost it: the robot kept its previous command.
    pub lost: bool,
    /// When the robot applied it: at t_r = t_k − τ_r, or on arrival when it came later
    /// (none: lost or not recorded).
    pub applied_at_ns: Option<u64>,
}

/// The decision as logged, and where it sits.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decision {
    /// k: the robot's decisions counted from 0.
    pub k: usize,
    /// How many decisions the robot has in the recording.
    pub of: usize,
    /// When it left the Centre, ns.
    pub log_time_ns: u64,
    /// Every field of the logged `formlog.TriggerDecision`.
    #[serde(flatten)]
    pub logged: TriggerDecision,
}

/// The whole chain behind one decision of one robot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Explanation {
    /// The robot explained.
    pub robot_id: RobotId,
    /// The decision.
    pub decision: Decision,
    /// Measurements of this robot folded into its UKF since its previous decision, and the
    /// one requested for this update wherever it arrived.
    pub measurements: Vec<FoldedMeasurement>,
    /// The measurement request made for this update (none: the update came too soon for a
    /// request to reach the cameras, Remark 5).
    pub request: Option<Request>,
    /// The UKF prediction to t_k the law used (none when the robot was never measured).
    pub ukf: Option<UkfState>,
    /// The control step.
    pub control: Control,
    /// The command.
    pub command: Command,
    /// Why the next update is when it is.
    pub why_next: WhyNext,
}

/// Seconds with the unit, short: "12.34 s", "80 ms".
pub(crate) fn secs_str(ns: u64) -> String {
    if ns < 1_000_000_000 {
        format!("{} ms", ns as f64 / 1e6)
    } else {
        format!("{} s", ns as f64 / 1e9)
    }
}

/// A Lyapunov value, three significant digits.
pub(crate) fn v_str(v: f64) -> String {
    format!("{v:.3e}")
}

/// What `explain` needs of the run: its configuration and the Centre's parameters.
pub struct Run {
    formation: Formation,
    params: CentreParams,
}

impl Run {
    /// The run of a recording's configuration.
    pub fn new(cfg: &Config) -> Self {
        Run { formation: Formation::new(&cfg.path, &cfg.robots), params: CentreParams::new(cfg) }
    }
}

/// The id `robot` as given on the command line, if the run at `path` has that robot.
fn robot_id(path: &Path, cfg: &Config, robot: u32) -> Result<RobotId, ExplainError> {
    let robots = cfg.robots.len();
    RobotId::try_from(robot).ok().filter(|id| id.index() < robots).ok_or_else(|| ExplainError::NoRobot {
        path: path.into(),
        robot,
        robots,
    })
}

/// Finds the decision of `robot` that `select` names: an index into `decisions.all`, and k.
pub fn select(
    path: &Path,
    cfg: &Config,
    decisions: &Decisions,
    robot: u32,
    sel: Select,
) -> Result<(usize, usize), ExplainError> {
    let mine = decisions.of_robot(robot_id(path, cfg, robot)?);
    let bad_time = |at: f64, why: String| ExplainError::BadTime { path: path.into(), at, why };
    let k = match sel {
        Select::Index(k) if k < mine.len() => k,
        Select::Index(k) => {
            return Err(ExplainError::NoDecision { path: path.into(), k, robot, count: mine.len() })
        }
        Select::At(at) => {
            let end = secs(decisions.end_ns);
            if !at.is_finite() || at < 0.0 {
                return Err(bad_time(at, format!("give seconds from 0 to the recording's end, {end} s")));
            }
            if at > end {
                return Err(bad_time(at, format!("past the end of the recording ({end} s)")));
            }
            let n = mine.partition_point(|&i| secs(decisions.all[i].decision.t_ns) <= at);
            let Some(k) = n.checked_sub(1) else {
                let first = mine.first().map(|&i| secs(decisions.all[i].decision.t_ns));
                let why = match first {
                    Some(t) => format!("before robot {robot}'s first update at {t} s"),
                    None => format!("robot {robot} has no decision in the recording"),
                };
                return Err(bad_time(at, why));
            };
            k
        }
    };
    Ok((mine[k], k))
}

/// The window of inputs a decision of `robot` folds: since its previous decision's tick.
pub fn want(decisions: &Decisions, run: &Run, robot: RobotId, of_robot: &[usize], k: usize) -> Want {
    let d = &decisions.all[of_robot[k]];
    let after_seq = k
        .checked_sub(1)
        .map_or(0, |p| decisions.tick_seq(&decisions.all[of_robot[p]], run.params.delays.tau_c));
    Want {
        robot,
        t_ns: d.decision.t_ns,
        group: d.decision.robot_ids.clone(),
        after_seq,
        until_seq: decisions.tick_seq(d, run.params.delays.tau_c),
    }
}

/// Assembles the explanation of decision `k` (of `of` decisions) of `robot` from the chain.
pub fn assemble(
    path: &Path,
    run: &Run,
    chain: &Chain,
    logged: &index::LoggedDecision,
    robot: RobotId,
    (k, of): (usize, usize),
) -> Result<Explanation, ExplainError> {
    let d = &logged.decision;
    let missing = |what: String| ExplainError::Incomplete { path: path.into(), t: secs(d.t_ns), what };
    let command_of = |r: RobotId| {
        chain.commands.get(&(r.get(), d.t_ns)).ok_or_else(|| missing(format!("command for robot {r}")))
    };
    let mine = command_of(robot)?;
    let mut held = Vec::new();
    let mut holding = Vec::new();
    for &r in &d.robot_ids {
        let c = &command_of(r)?.command;
        held.push(HeldRobot { index: r.index(), pose: c.state, v: c.v, omega: c.omega });
        if c.hold {
            holding.push(r);
        }
    }
    let inputs =
        why::Inputs { formation: &run.formation, held: &held, stc: run.params.stc(d.threshold), holding };
    let handed = chain.measurements.get(&(robot.get(), d.t_ns)).map_or(&[][..], |v| v.as_slice());
    Ok(Explanation {
        robot_id: robot,
        decision: Decision { k, of, log_time_ns: logged.log_time_ns, logged: d.clone() },
        measurements: handed.iter().map(|h| folded(h, d.t_ns, chain)).collect(),
        request: chain
            .requests
            .values()
            .find(|r| r.request.for_update_at_ns == d.t_ns && r.request.robot_ids.contains(&robot))
            .map(|r| Request {
                request_id: r.request.request_id,
                sent_at_ns: r.sent_at_ns,
                acquire_at_ns: r.request.acquire_at_ns,
            }),
        ukf: chain.predictions.get(&(robot.get(), d.t_ns)).cloned(),
        control: control(&mine.command, run.params.gains),
        command: command(mine),
        why_next: why::why_next(d, &inputs),
    })
}

fn folded(h: &Handed, t_k: u64, chain: &Chain) -> FoldedMeasurement {
    let m = &h.measurement;
    let for_update_at_ns = chain.requests.get(&m.request_id).map(|r| r.request.for_update_at_ns);
    FoldedMeasurement {
        camera_id: m.camera_id,
        request_id: m.request_id,
        for_update_at_ns,
        for_this_update: for_update_at_ns == Some(t_k),
        acquired_at_ns: m.acquired_at_ns,
        arrived_at_ns: h.arrived_at_ns,
        age_at_t_k_s: (t_k as f64 - m.acquired_at_ns as f64) / 1e9,
        pose: m.pose,
        correction: h.correction.clone(),
    }
}

fn control(c: &VelocityCommand, gains: Gains) -> Control {
    let law = (!c.hold).then(|| {
        let e = errors(c.state, &c.reference);
        let u = control_law(c.state, &c.reference, gains);
        Law {
            d: e.d,
            alpha: e.alpha,
            e_theta: e.e_theta,
            v_md: u.v_md,
            theta_md: u.theta_md,
            theta_md_dot: u.theta_md_dot,
            v: u.v,
            omega: u.omega,
            equals_command: u.v.to_bits() == c.v.to_bits() && u.omega.to_bits() == c.omega.to_bits(),
        }
    });
    Control { reference: c.reference, state: c.state, hold: c.hold, law }
}

fn command(c: &LoggedCommand) -> Command {
    let delivered_at_ns = c.network.as_ref().and_then(|n| n.delivered_at_ns);
    Command {
        logged: c.command.clone(),
        sent_at_ns: c.sent_at_ns,
        delivery_recorded: c.network.is_some(),
        delivered_at_ns,
        lost: c.network.as_ref().is_some_and(|n| n.delivered_at_ns.is_none()),
        // The robot applies a command at t_r, or on arrival when it comes after t_r.
        applied_at_ns: delivered_at_ns.map(|t| t.max(c.command.apply_at_ns)),
    }
}

/// Explains one decision of `robot` in the recording at `path`, run with `cfg`.
pub fn explain(path: &Path, cfg: &Config, robot: u32, sel: Select) -> Result<Explanation, ExplainError> {
    let decisions = index::read_decisions(path)?;
    let (_, k) = select(path, cfg, &decisions, robot, sel)?;
    let id = robot_id(path, cfg, robot)?;
    let mine = decisions.of_robot(id);
    let run = Run::new(cfg);
    let w = want(&decisions, &run, id, &mine, k);
    let chain = index::read_chain(path, std::slice::from_ref(&w))?;
    assemble(path, &run, &chain, &decisions.all[mine[k]], id, (k, mine.len()))
}

/// Explains every decision of every robot (the report's timeline), in decision order: for
/// each decision, one explanation per robot it updated.
pub fn explain_all(path: &Path, cfg: &Config) -> Result<Vec<Vec<Explanation>>, ExplainError> {
    let decisions = index::read_decisions(path)?;
    let run = Run::new(cfg);
    let per_robot: Vec<Vec<usize>> =
        (0..cfg.robots.len()).map(|i| decisions.of_robot(RobotId::from_index(i))).collect();
    let mut wants = Vec::new();
    for (i, mine) in per_robot.iter().enumerate() {
        wants.extend((0..mine.len()).map(|k| want(&decisions, &run, RobotId::from_index(i), mine, k)));
    }
    let chain = index::read_chain(path, &wants)?;
    // Each robot's k for each decision index, walked in order.
    let mut next_k = vec![0usize; per_robot.len()];
    let mut out = Vec::with_capacity(decisions.all.len());
    for logged in &decisions.all {
        let mut group = Vec::new();
        for &r in &logged.decision.robot_ids {
            let Some(k) = next_k.get_mut(r.index()) else { continue };
            let n = per_robot[r.index()].len();
            group.push(assemble(path, &run, &chain, logged, r, (*k, n))?);
            *k += 1;
        }
        out.push(group);
    }
    Ok(out)
}
