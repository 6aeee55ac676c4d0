//! Packet loss on every message kind (requests, measurements, commands): the Centre keeps
//! asking for measurements, so no robot stands still or updates without end, and the
//! formation tracks nearly as well as without loss (the targets of the hardening issue,
//! over seeds 1–20 at 5 % loss).

use formlog_core::analysis::RunMetrics;
use formlog_core::config;
use formlog_core::run;
use formlog_core::Strategy;
use formlog_core::{NullSink, Sink, SinkError};
use formlog_schemas::{Message, RobotId};
use rayon::prelude::*;

fn lab(seed: u64, loss: f64) -> config::Config {
    let overrides = vec![format!("world.loss={loss}")];
    let mut cfg = config::load("paper-lab", &overrides).unwrap();
    cfg.run.seed = seed;
    cfg
}

fn metrics(seed: u64, loss: f64, strategy: Strategy) -> RunMetrics {
    run(&lab(seed, loss), strategy, &mut NullSink).unwrap().metrics
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len();
    (xs[(n - 1) / 2] + xs[n / 2]) / 2.0
}

/// For one strategy over seeds 1–20: (the largest ratio of a robot's updates with loss to
/// without, the median and the largest ratio of formation d_RMS).
fn loss_ratios(strategy: Strategy, loss: f64) -> (f64, f64, f64) {
    let pairs: Vec<(RunMetrics, RunMetrics)> = (1..=20u64)
        .into_par_iter()
        .map(|s| (metrics(s, 0.0, strategy), metrics(s, loss, strategy)))
        .collect();
    let updates = pairs
        .iter()
        .flat_map(|(a, b)| {
            a.robots.iter().zip(&b.robots).map(|(ra, rb)| rb.updates as f64 / ra.updates as f64)
        })
        .fold(0.0, f64::max);
    let d: Vec<f64> = pairs.iter().map(|(a, b)| b.formation.d_rms_m / a.formation.d_rms_m).collect();
    let worst = d.iter().copied().fold(0.0, f64::max);
    (updates, median(d), worst)
}

#[test]
fn five_percent_loss_keeps_every_robot_tracking() {
    for strategy in [Strategy::Centralized, Strategy::Decentralized] {
        let (updates, median, worst) = loss_ratios(strategy, 0.05);
        assert!(updates <= 3.0, "{strategy}: a robot made {updates:.2}× its loss-free updates");
        assert!(median <= 1.5, "{strategy}: median formation d_RMS {median:.2}× the loss-free run");
        assert!(worst <= 2.0, "{strategy}: a seed's formation d_RMS is {worst:.2}× the loss-free run");
    }
}

/// Counts what the Centre did for one robot: requests naming it, and its commands.
#[derive(Default)]
struct RobotLog {
    robot: u32,
    requests: Vec<u64>,
    commands: Vec<(u64, bool)>,
}

impl Sink for RobotLog {
    fn record(&mut self, log: u64, _: u64, m: &Message) -> Result<(), SinkError> {
        match m {
            Message::MeasurementRequest(r) if r.robot_ids.iter().any(|id| id.get() == self.robot) => {
                self.requests.push(log)
            }
            Message::VelocityCommand(c) if c.robot_id.get() == self.robot => {
                self.commands.push((log, c.hold))
            }
            _ => {}
        }
        Ok(())
    }
}

#[test]
fn a_robot_never_measured_keeps_being_asked_for_and_is_held_apart() {
    // 99 % loss: robot 2 goes a long time before a request and its measurement both get
    // through (seed 1: longer than a second).
    let mut cfg = lab(1, 0.99);
    cfg.run.duration = 5.0;
    let mut log = RobotLog { robot: 2, ..RobotLog::default() };
    let out = run(&cfg, Strategy::Decentralized, &mut log).unwrap();
    let held: Vec<u64> = log.commands.iter().take_while(|(_, hold)| *hold).map(|(t, _)| *t).collect();
    let measured_from = log.commands.get(held.len()).map_or(out.end_ns, |(t, _)| *t);
    assert!(measured_from > 1_000_000_000, "robot 2 measured by {measured_from} ns");
    // Holding commands are counted apart, and only they are.
    let r2 = &out.metrics.robots[RobotId::try_from(2).unwrap().index()];
    assert_eq!(r2.hold_updates, held.len() as u64);
    assert!(log.commands[held.len()..].iter().all(|(_, hold)| !hold));
    // While unmeasured, the Centre never stops asking: no gap between requests longer than
    // one measurement round trip (paper-lab: τ_s + 3τ_t + 2τ_c + τ_r = 0.25 s).
    let asked: Vec<u64> = log.requests.iter().copied().filter(|&t| t < measured_from).collect();
    let gaps = asked.windows(2).map(|w| w[1] - w[0]).max().unwrap();
    assert!(gaps <= 250_000_000, "a {gaps} ns gap between requests");
    // …and it does not re-command a held robot every Δ: one update per request at most.
    assert!(held.len() <= asked.len() + 1, "{} holds for {} requests", held.len(), asked.len());
}
