//! The series the figures are drawn from (the paper's Fig. 4–6), gathered from the
//! message stream of a run or a recording.

use crate::controller::control::lyapunov;
use crate::sink::{Sink, SinkError};
use crate::time::secs;
use formlog_schemas::Message;

/// One robot's series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobotSeries {
    /// Sample instants (every Δ), s.
    pub t: Vec<f64>,
    /// True position, m.
    pub xy: Vec<(f64, f64)>,
    /// Reference position, m.
    pub ref_xy: Vec<(f64, f64)>,
    /// Reference linear velocity, m/s.
    pub ref_v: Vec<f64>,
    /// Reference angular velocity, rad/s.
    pub ref_omega: Vec<f64>,
    /// V_n (9) of the true pose.
    pub lyapunov: Vec<f64>,
    /// Command instants t_k (effective), s.
    pub cmd_t: Vec<f64>,
    /// Linear velocity commands, m/s.
    pub cmd_v: Vec<f64>,
    /// Angular velocity commands, rad/s.
    pub cmd_omega: Vec<f64>,
}

/// Everything the figures of one run need.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotData {
    /// Strategy name.
    pub strategy: String,
    /// K_v, for V_n.
    pub kv: f64,
    /// Per robot, by id.
    pub robots: Vec<RobotSeries>,
    /// Update instants and the interval to the next one (t_k s, t_{k+1} − t_k s, robot id or 0 for all).
    pub events: Vec<(f64, f64, u32)>,
    /// The trigger threshold the decisions carry: V0 (periodic, centralized) or V0/N
    /// (decentralized); none before the first decision.
    pub threshold: Option<f64>,
}

impl PlotData {
    /// Empty series for a run of `robots` robots.
    pub fn new(strategy: &str, kv: f64, robots: usize) -> Self {
        PlotData {
            strategy: strategy.to_string(),
            kv,
            robots: vec![RobotSeries::default(); robots],
            events: Vec::new(),
            threshold: None,
        }
    }

    /// Takes one message.
    pub fn add(&mut self, m: &Message) {
        match m {
            Message::TruePose(p) => {
                let Some(r) = self.robots.get_mut(p.robot_id.index()) else {
                    return;
                };
                r.t.push(secs(p.stamp_ns));
                r.xy.push((p.pose.x, p.pose.y));
                r.ref_xy.push((p.reference.x, p.reference.y));
                r.ref_v.push(p.reference.v);
                r.ref_omega.push(p.reference.omega);
                r.lyapunov.push(lyapunov(p.pose, &p.reference, self.kv));
            }
            Message::VelocityCommand(c) => {
                let Some(r) = self.robots.get_mut(c.robot_id.index()) else {
                    return;
                };
                r.cmd_t.push(secs(c.effective_at_ns));
                r.cmd_v.push(c.v);
                r.cmd_omega.push(c.omega);
            }
            Message::TriggerDecision(d) => {
                self.threshold.get_or_insert(d.threshold);
                let robot =
                    if d.robot_ids.len() == 1 && self.robots.len() > 1 { d.robot_ids[0].get() } else { 0 };
                self.events.push((secs(d.t_ns), secs(d.next_t_ns.saturating_sub(d.t_ns)), robot));
            }
            _ => {}
        }
    }

    /// V0, the threshold of the formation's V (26), from the logged threshold.
    pub fn v0(&self) -> Option<f64> {
        let n = self.robots.len().max(1) as f64;
        self.threshold.map(|t| if self.strategy == "decentralized" { t * n } else { t })
    }

    /// The formation's V (10) at each sample: the sum of the robots' V_n.
    pub fn formation_lyapunov(&self) -> Vec<f64> {
        let n = self.robots.iter().map(|r| r.lyapunov.len()).min().unwrap_or(0);
        (0..n).map(|i| self.robots.iter().map(|r| r.lyapunov[i]).sum()).collect()
    }
}

impl Sink for PlotData {
    fn record(&mut self, _: u64, _: u64, m: &Message) -> Result<(), SinkError> {
        self.add(m);
        Ok(())
    }
}
