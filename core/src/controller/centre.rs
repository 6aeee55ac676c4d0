//! The remote centre (§5): trajectory generation, one UKF per robot, the trigger policy
//! and the delay-compensated scheduling of measurements and commands.
//!
//! A sans-IO state machine (DESIGN.md §1): it is driven only by timestamped inputs (a
//! measurement arrived; the clock reached a grid tick) and returns timestamped outputs.
//! It reads no clock, file or socket; simulation, replay and a live driver run this code.

use crate::config::Config;
use crate::controller::control::{control_law, Gains};
use crate::controller::estimation::{row_major, Folded, Ukf};
use crate::controller::trajectory::Formation;
use crate::controller::trigger::{
    lyapunov_held, lyapunov_now, predict_next, HeldRobot, Prediction, StcParams, Strategy,
};
use formlog_schemas::{
    CameraMeasurement, MeasurementRequest, Message, Pose2D, Reference, TriggerDecision, TriggerReason,
    UkfPhase, UkfState, VelocityCommand,
};
use std::collections::{BTreeMap, BTreeSet};

/// An output of the Centre and the instant it leaves the Centre.
#[derive(Debug, Clone, PartialEq)]
pub struct Emitted {
    /// Emission time, ns (the input's time plus τ_c for decisions).
    pub at_ns: u64,
    /// The message.
    pub message: Message,
}

/// The delays the Centre compensates (§5.1), ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delays {
    /// τ_s.
    pub tau_s: u64,
    /// τ_t.
    pub tau_t: u64,
    /// τ_c.
    pub tau_c: u64,
    /// τ_r.
    pub tau_r: u64,
}

impl Delays {
    /// τ_s + 2τ_t + τ_c + τ_r: how long before t_k the measurement must be acquired.
    pub fn acquisition_lead(&self) -> u64 {
        self.tau_s + 2 * self.tau_t + self.tau_c + self.tau_r
    }
    /// τ_t + τ_c + τ_r: how long before t_k the Centre computes the update for t_k.
    pub fn decision_lead(&self) -> u64 {
        self.tau_t + self.tau_c + self.tau_r
    }
}

#[derive(Debug, Clone)]
struct Group {
    robots: Vec<usize>,
    threshold: f64,
    /// t_k of the next update.
    next_update: u64,
    /// Why the next update is scheduled then.
    next_reason: TriggerReason,
    /// The latest update instant a request was considered for.
    requested_until: Option<u64>,
}

/// The remote centre.
#[derive(Debug, Clone)]
pub struct Centre {
    strategy: Strategy,
    formation: Formation,
    gains: Gains,
    stc: StcParams,
    delays: Delays,
    delta: u64,
    duration: u64,
    nominal_initial: Vec<Pose2D>,
    ukfs: Vec<Ukf>,
    groups: Vec<Group>,
    /// True once [`Centre::start`] ran.
    started: bool,
    next_request_id: u64,
    /// request_id → the update instant it is for.
    open_requests: BTreeMap<u64, u64>,
    /// Per robot: the update instants whose requested measurement has arrived.
    measured_for: Vec<BTreeSet<u64>>,
}

impl Centre {
    /// A Centre for a validated config running `strategy`.
    pub fn new(cfg: &Config, strategy: Strategy) -> Self {
        let n = cfg.robots.len();
        let delta = cfg.delta_ns();
        let threshold = strategy.threshold(cfg.controller.v0, n);
        let groups = strategy
            .groups(n)
            .into_iter()
            .map(|robots| Group {
                robots,
                threshold,
                next_update: 0,
                next_reason: TriggerReason::Initial,
                requested_until: None,
            })
            .collect();
        Centre {
            strategy,
            formation: Formation::new(&cfg.path, &cfg.robots),
            gains: Gains { kv: cfg.controller.kv, kw: cfg.controller.kw },
            stc: StcParams {
                kv: cfg.controller.kv,
                threshold,
                delta_ns: delta,
                t_min_ns: cfg.ns(cfg.controller.t_min),
                t_max_ns: cfg.ns(cfg.controller.t_max),
            },
            delays: Delays {
                tau_s: cfg.ns(cfg.delays.tau_s),
                tau_t: cfg.ns(cfg.delays.tau_t),
                tau_c: cfg.ns(cfg.delays.tau_c),
                tau_r: cfg.ns(cfg.delays.tau_r),
            },
            delta,
            duration: cfg.duration_ns(),
            nominal_initial: cfg
                .robots
                .iter()
                .map(|r| Pose2D { x: r.initial[0], y: r.initial[1], theta: r.initial[2] })
                .collect(),
            ukfs: (0..n).map(|_| Ukf::new(&cfg.estimator)).collect(),
            groups,
            started: false,
            next_request_id: 1,
            open_requests: BTreeMap::new(),
            measured_for: vec![BTreeSet::new(); n],
        }
    }

    /// The strategy this Centre runs.
    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    /// The formation references (shared with the world for truth records).
    pub fn formation(&self) -> &Formation {
        &self.formation
    }

    /// Input: a camera measurement arrived at `now_ns`. Folds it into the robot's UKF at
    /// its acquisition time.
    pub fn on_measurement(&mut self, now_ns: u64, m: &CameraMeasurement) -> Vec<Emitted> {
        let Some(index) = (m.robot_id as usize).checked_sub(1).filter(|i| *i < self.ukfs.len()) else {
            return Vec::new();
        };
        if let Some(&for_update) = self.open_requests.get(&m.request_id) {
            self.measured_for[index].insert(for_update);
        }
        match self.ukfs[index].fold(m.acquired_at_ns, m.pose) {
            Folded::Corrected(e) => vec![Emitted {
                at_ns: now_ns,
                message: Message::UkfState(UkfState {
                    robot_id: m.robot_id,
                    stamp_ns: e.t_ns,
                    phase: UkfPhase::Correct,
                    mean: e.mean,
                    covariance: row_major(&e.cov),
                    fallback: e.fallback,
                }),
            }],
            Folded::Stale => Vec::new(),
        }
    }

    /// Input: the run starts at `now_ns` (before its first tick). Requests the first
    /// measurements; the first update t_0 is the earliest instant they can serve.
    pub fn start(&mut self, now_ns: u64) -> Vec<Emitted> {
        let mut out = Vec::new();
        if self.started {
            return out;
        }
        self.started = true;
        let first = now_ns + self.delays.tau_t + self.delays.acquisition_lead();
        for g in &mut self.groups {
            g.next_update = first;
        }
        for gi in 0..self.groups.len() {
            self.request_known_updates(gi, now_ns, &mut out);
        }
        out
    }

    /// Input: the clock reached the grid instant `now_ns`. Runs every update due now.
    pub fn on_tick(&mut self, now_ns: u64) -> Vec<Emitted> {
        let mut out = Vec::new();
        if !self.started {
            return out;
        }
        for gi in 0..self.groups.len() {
            let t_k = self.groups[gi].next_update;
            if t_k < self.duration && t_k - self.delays.decision_lead() == now_ns {
                self.decide(gi, now_ns, &mut out);
            }
        }
        out
    }

    /// The latest update instant of a group known now: the next one, or for periodic control
    /// (whose instants are all known) the end of the measurement pipeline.
    fn known_horizon(&self, gi: usize) -> u64 {
        let next = self.groups[gi].next_update;
        match self.strategy {
            Strategy::Periodic => {
                let depth = (self.delays.acquisition_lead() + self.delays.tau_t + self.delays.tau_c)
                    .div_ceil(self.delta);
                next + depth * self.delta
            }
            _ => next,
        }
    }

    /// Requests a measurement for every known update not yet requested whose acquisition
    /// instant the request can still reach (Remark 5: otherwise that update runs on the
    /// UKF prediction alone).
    fn request_known_updates(&mut self, gi: usize, send_at: u64, out: &mut Vec<Emitted>) {
        // Known instants are on the grid from the next update to the horizon; only the ones
        // after the last considered are new.
        let next = self.groups[gi].next_update;
        let first = self.groups[gi].requested_until.map_or(next, |r| next.max(r + self.delta));
        for u in (first..=self.known_horizon(gi)).step_by(self.delta as usize) {
            if u >= self.duration {
                break;
            }
            self.groups[gi].requested_until = Some(u);
            let lead = self.delays.acquisition_lead();
            if u < lead || u - lead < send_at + self.delays.tau_t {
                continue;
            }
            let request_id = self.next_request_id;
            self.next_request_id += 1;
            self.open_requests.insert(request_id, u);
            out.push(Emitted {
                at_ns: send_at,
                message: Message::MeasurementRequest(MeasurementRequest {
                    request_id,
                    robot_ids: self.groups[gi].robots.iter().map(|i| *i as u32 + 1).collect(),
                    acquire_at_ns: u - lead,
                    for_update_at_ns: u,
                }),
            });
        }
    }

    fn decide(&mut self, gi: usize, now_ns: u64, out: &mut Vec<Emitted>) {
        let at = now_ns + self.delays.tau_c;
        let t_k = self.groups[gi].next_update;
        let robots = self.groups[gi].robots.clone();
        let mut held = Vec::with_capacity(robots.len());
        let mut measured = true;
        for &i in &robots {
            let id = i as u32 + 1;
            measured &= self.measured_for[i].contains(&t_k);
            self.measured_for[i] = self.measured_for[i].split_off(&(t_k + 1));
            let reference = self.formation.reference(i, t_k);
            let (state, v, omega) = match self.ukfs[i].estimate_at(t_k) {
                Some(e) => {
                    out.push(Emitted {
                        at_ns: at,
                        message: Message::UkfState(UkfState {
                            robot_id: id,
                            stamp_ns: t_k,
                            phase: UkfPhase::Predict,
                            mean: e.mean,
                            covariance: row_major(&e.cov),
                            fallback: e.fallback,
                        }),
                    });
                    let u = control_law(e.mean, &reference, self.gains);
                    (e.mean, u.v, u.omega)
                }
                // Never measured (its first measurement was lost): hold the robot still.
                None => (self.nominal_initial[i], 0.0, 0.0),
            };
            self.ukfs[i].schedule_command(t_k, v, omega);
            out.push(Emitted {
                at_ns: at,
                message: Message::Reference(Reference { robot_id: id, stamp_ns: t_k, reference }),
            });
            out.push(Emitted {
                at_ns: at,
                message: Message::VelocityCommand(VelocityCommand {
                    robot_id: id,
                    v,
                    omega,
                    effective_at_ns: t_k,
                    apply_at_ns: t_k - self.delays.tau_r,
                    state,
                    reference,
                }),
            });
            held.push(HeldRobot { index: i, pose: state, v, omega });
        }
        let group = &self.groups[gi];
        let lyapunov = lyapunov_now(&self.formation, &held, t_k, self.stc.kv);
        let stc = StcParams { threshold: group.threshold, ..self.stc };
        let prediction = match self.strategy {
            Strategy::Periodic => Prediction {
                next_t_ns: t_k + self.delta,
                reason: TriggerReason::Periodic,
                lyapunov: lyapunov_held(&self.formation, &held, t_k, t_k + self.delta, self.stc.kv),
            },
            _ => predict_next(&self.formation, &held, t_k, &stc),
        };
        out.push(Emitted {
            at_ns: at,
            message: Message::TriggerDecision(TriggerDecision {
                strategy: self.strategy.name().to_string(),
                robot_ids: robots.iter().map(|i| *i as u32 + 1).collect(),
                t_ns: t_k,
                next_t_ns: prediction.next_t_ns,
                reason: group.next_reason,
                next_reason: prediction.reason,
                threshold: group.threshold,
                lyapunov,
                predicted_next_lyapunov: prediction.lyapunov,
                measured,
            }),
        });
        let group = &mut self.groups[gi];
        group.next_update = prediction.next_t_ns;
        group.next_reason = prediction.reason;
        // Measurements for t_k (of any group) have arrived by now; later ones are too late.
        self.open_requests.retain(|_, u| *u > t_k);
        self.request_known_updates(gi, at, out);
    }
}
