//! What a run's messages measure, computed from the message stream on a live run and on a
//! recording alike: the run metrics (docs/RULES.md §7), which every run's sink stack counts,
//! and the series of the paper's figures ([`plotdata`]). Below the runtime and the
//! recordings, which both use it; it reads no file.

pub(crate) mod plotdata;

use formlog_schemas::{Message, RobotId};
use serde::{Deserialize, Serialize};

/// Metrics of one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotMetrics {
    /// 1-based robot id.
    pub id: u32,
    /// Control updates (velocity commands) of this robot.
    pub updates: u64,
    /// Of those, commands that only held a never-measured robot still.
    #[serde(default)]
    pub hold_updates: u64,
    /// RMS of the distance error (2) over every Δ sample, m.
    pub d_rms_m: f64,
    /// L2 norm of the distance error over the run, sqrt(∫ d² dt) (trapezoidal rule over
    /// the samples), m·√s.
    #[serde(default)]
    pub d_l2_m: f64,
}

/// Metrics of the formation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FormationMetrics {
    /// Update events (periodic / centralized: one per instant; decentralized: per robot).
    pub updates: u64,
    /// Sum of the robots' d_RMS (the paper's convention), m.
    pub d_rms_m: f64,
    /// Sum of the robots' d_L2, m·√s.
    #[serde(default)]
    pub d_l2_m: f64,
}

/// The metrics of one run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// Per robot, by id.
    pub robots: Vec<RobotMetrics>,
    /// The formation.
    pub formation: FormationMetrics,
    /// Requests + measurements + commands put on the wireless network.
    pub wireless_messages: u64,
    /// Of those, lost.
    pub lost_messages: u64,
    /// Updates that ran on the UKF prediction alone (no fresh measurement in time).
    pub unmeasured_updates: u64,
    /// Inputs the Centre refused (for example a measurement of a robot the run does not
    /// have); each is on `/centre/rejected` with its reason.
    #[serde(default)]
    pub rejected_inputs: u64,
}

/// ∫ d² dt by the trapezoidal rule over samples in time order.
#[derive(Debug, Clone, Copy, Default)]
struct L2Integral {
    last: Option<(u64, f64)>,
    integral: f64,
}

impl L2Integral {
    fn add(&mut self, t_ns: u64, d: f64) {
        if let Some((t0, d0)) = self.last {
            let dt = t_ns.saturating_sub(t0) as f64 * 1e-9;
            self.integral += 0.5 * (d0 * d0 + d * d) * dt;
        }
        self.last = Some((t_ns, d));
    }

    fn norm(&self) -> f64 {
        libm::sqrt(self.integral)
    }
}

/// Accumulates [`RunMetrics`] from messages.
#[derive(Debug, Clone, Default)]
pub struct MetricsAccumulator {
    updates: Vec<u64>,
    holds: Vec<u64>,
    sq_err: Vec<f64>,
    samples: Vec<u64>,
    l2: Vec<L2Integral>,
    /// The same from the estimate each command was computed on (for field runs, which
    /// have no true pose).
    estimated: Vec<(f64, u64, L2Integral)>,
    events: u64,
    unmeasured: u64,
    wireless: u64,
    lost: u64,
    rejected: u64,
}

impl MetricsAccumulator {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    fn slot(&mut self, robot_id: RobotId) -> usize {
        let i = robot_id.index();
        if self.updates.len() <= i {
            self.updates.resize(i + 1, 0);
            self.holds.resize(i + 1, 0);
            self.sq_err.resize(i + 1, 0.0);
            self.samples.resize(i + 1, 0);
            self.l2.resize(i + 1, L2Integral::default());
            self.estimated.resize(i + 1, (0.0, 0, L2Integral::default()));
        }
        i
    }

    /// Counts one message.
    pub fn add(&mut self, m: &Message) {
        match m {
            Message::VelocityCommand(c) => {
                let i = self.slot(c.robot_id);
                if c.stop {
                    return; // a capture's safety stop, not a control update
                }
                self.updates[i] += 1;
                self.holds[i] += u64::from(c.hold);
                if !c.hold {
                    let d = libm::hypot(c.reference.x - c.state.x, c.reference.y - c.state.y);
                    let e = &mut self.estimated[i];
                    e.0 += d * d;
                    e.1 += 1;
                    e.2.add(c.effective_at_ns, d);
                }
            }
            Message::TriggerDecision(d) => {
                self.events += 1;
                self.unmeasured += u64::from(!d.measured);
            }
            Message::TruePose(p) => {
                let i = self.slot(p.robot_id);
                self.sq_err[i] += p.distance_error * p.distance_error;
                self.samples[i] += 1;
                self.l2[i].add(p.stamp_ns, p.distance_error);
            }
            Message::NetworkEvent(e) => {
                self.wireless += 1;
                self.lost += u64::from(e.delivered_at_ns.is_none());
            }
            Message::RejectedInput(_) => self.rejected += 1,
            _ => {}
        }
    }

    /// Robot `i`'s distance-error samples: from the true poses (every Δ) when there are
    /// any, else from the estimates its commands were computed on (at every update).
    fn distance(&self, i: usize) -> (f64, u64, L2Integral) {
        if self.samples[i] > 0 {
            (self.sq_err[i], self.samples[i], self.l2[i])
        } else {
            self.estimated[i]
        }
    }

    /// The metrics so far.
    pub fn finish(&self) -> RunMetrics {
        let robots: Vec<RobotMetrics> = (0..self.updates.len())
            .map(|i| RobotMetrics {
                id: RobotId::from_index(i).get(),
                updates: self.updates[i],
                hold_updates: self.holds[i],
                d_l2_m: self.distance(i).2.norm(),
                d_rms_m: match self.distance(i) {
                    (_, 0, _) => 0.0,
                    (sq, n, _) => libm::sqrt(sq / n as f64),
                },
            })
            .collect();
        let d_rms_m = robots.iter().map(|r| r.d_rms_m).sum();
        let d_l2_m = robots.iter().map(|r| r.d_l2_m).sum();
        RunMetrics {
            robots,
            formation: FormationMetrics { updates: self.events, d_rms_m, d_l2_m },
            wireless_messages: self.wireless,
            lost_messages: self.lost,
            unmeasured_updates: self.unmeasured,
            rejected_inputs: self.rejected,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formlog_schemas::*;

    fn truth(robot_id: u32, d: f64) -> Message {
        truth_at(robot_id, 0, d)
    }

    fn truth_at(robot_id: u32, stamp_ns: u64, d: f64) -> Message {
        Message::TruePose(TruePose {
            robot_id: RobotId::try_from(robot_id).unwrap(),
            stamp_ns,
            pose: Pose2D::default(),
            v: 0.0,
            omega: 0.0,
            reference: ReferenceState::default(),
            distance_error: d,
        })
    }

    #[test]
    fn rms_and_formation_sum_by_hand() {
        let mut m = MetricsAccumulator::new();
        // Robot 1: errors 3 and 4 → RMS √12.5; robot 2: 1 and 1 → 1.
        for (r, d) in [(1, 3.0), (1, 4.0), (2, 1.0), (2, 1.0)] {
            m.add(&truth(r, d));
        }
        let out = m.finish();
        assert_eq!(out.robots[0].d_rms_m, libm::sqrt(12.5));
        assert_eq!(out.robots[1].d_rms_m, 1.0);
        assert_eq!(out.formation.d_rms_m, libm::sqrt(12.5) + 1.0);
    }

    #[test]
    fn l2_norm_by_hand() {
        let mut m = MetricsAccumulator::new();
        // Robot 1: d = 2 m held for 4 s (samples every second) → sqrt(4 · 4) = 4.
        for k in 0..=4u64 {
            m.add(&truth_at(1, k * 1_000_000_000, 2.0));
        }
        // Robot 2: d rises 0 → 1 m over 1 s → trapezoid ½(0 + 1)·1 = 0.5 → √0.5.
        m.add(&truth_at(2, 0, 0.0));
        m.add(&truth_at(2, 1_000_000_000, 1.0));
        let out = m.finish();
        assert_eq!(out.robots[0].d_l2_m, 4.0);
        assert_eq!(out.robots[1].d_l2_m, libm::sqrt(0.5));
        assert_eq!(out.formation.d_l2_m, 4.0 + libm::sqrt(0.5));
    }
}
