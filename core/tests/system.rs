//! The whole system of the paper, run end to end in the library: counts, determinism,
//! pairing of noise, delay compensation and the paper's trend (Table 1).

use formlog_core::config::{self, Config};
use formlog_core::run;
use formlog_core::Strategy;
use formlog_core::{Sink, SinkError};
use formlog_schemas::{Message, RobotId, TriggerReason};

/// Keeps every message with its log time.
#[derive(Default)]
struct Collect(Vec<(u64, Message)>);

impl Sink for Collect {
    fn record(&mut self, log: u64, _: u64, m: &Message) -> Result<(), SinkError> {
        self.0.push((log, m.clone()));
        Ok(())
    }
}

fn collect(cfg: &Config, s: Strategy) -> (formlog_core::RunOutcome, Vec<(u64, Message)>) {
    let mut sink = Collect::default();
    let out = run(cfg, s, &mut sink).unwrap();
    (out, sink.0)
}

fn lab(overrides: &[&str]) -> Config {
    config::load("paper-lab", &overrides.iter().map(|s| s.to_string()).collect::<Vec<_>>()).unwrap()
}

#[test]
fn periodic_gives_6500_updates_in_65_s() {
    let cfg = config::load("paper-sim", &[]).unwrap();
    let (out, _) = collect(&cfg, Strategy::Periodic);
    assert_eq!(out.metrics.formation.updates, 6500);
    assert!(out.metrics.robots.iter().all(|r| r.updates == 6500));
    // 1 request + 3 measurements + 3 commands per update.
    assert_eq!(out.metrics.wireless_messages, 7 * 6500);
}

#[test]
fn same_seed_same_bytes_other_seed_other_noise() {
    let cfg = lab(&["run.duration=10"]);
    for s in Strategy::ALL {
        let (_, a) = collect(&cfg, s);
        let (_, b) = collect(&cfg, s);
        assert_eq!(a.len(), b.len());
        for (i, ((ta, ma), (tb, mb))) in a.iter().zip(&b).enumerate() {
            assert!(ta == tb && ma.to_json() == mb.to_json(), "{s}: first mismatch at message {i}");
        }
    }
    let (_, a) = collect(&cfg, Strategy::Centralized);
    let (_, c) = collect(&lab(&["run.duration=10", "run.seed=2"]), Strategy::Centralized);
    assert_ne!(
        a.iter().map(|(_, m)| m.to_json()).collect::<Vec<_>>(),
        c.iter().map(|(_, m)| m.to_json()).collect::<Vec<_>>()
    );
}

#[test]
fn strategies_on_one_seed_see_the_same_noise() {
    // Common random numbers: a camera measurement of the same robot by the same camera at
    // the same instant has the same noise whatever the strategy.
    let cfg = lab(&["run.duration=20"]);
    let noise_of = |s| {
        let (_, msgs) = collect(&cfg, s);
        let mut truth = std::collections::BTreeMap::new();
        let mut meas = Vec::new();
        for (_, m) in msgs {
            match m {
                Message::TruePose(p) => {
                    truth.insert((p.robot_id, p.stamp_ns), p.pose);
                }
                Message::CameraMeasurement(c) => meas.push(c),
                _ => {}
            }
        }
        (truth, meas)
    };
    // The noise itself (measurement − truth at the acquisition instant) is paired. Truth is
    // sampled every Δ and acquisitions are on the grid, so both are known exactly.
    let noise = |s| {
        let (truth, meas) = noise_of(s);
        meas.into_iter()
            .filter_map(|c| {
                truth
                    .get(&(c.robot_id, c.acquired_at_ns))
                    .map(|t| ((c.robot_id, c.camera_id, c.acquired_at_ns), (c.pose.x - t.x, c.pose.y - t.y)))
            })
            .collect::<std::collections::BTreeMap<_, _>>()
    };
    let a = noise(Strategy::Periodic);
    let b = noise(Strategy::Decentralized);
    let mut compared = 0;
    for (k, nb) in &b {
        if let Some(na) = a.get(k) {
            assert!((na.0 - nb.0).abs() < 1e-12 && (na.1 - nb.1).abs() < 1e-12, "{k:?}: {na:?} vs {nb:?}");
            compared += 1;
        }
    }
    assert!(compared > 10, "only {compared} paired draws");
}

#[test]
fn ideal_sensing_estimate_equals_truth_at_measurements() {
    let cfg = config::load("paper-sim", &["run.duration=20".into()]).unwrap();
    let (_, msgs) = collect(&cfg, Strategy::Centralized);
    let mut truth = std::collections::BTreeMap::new();
    for (_, m) in &msgs {
        if let Message::TruePose(p) = m {
            truth.insert((p.robot_id, p.stamp_ns), p.pose);
        }
    }
    let mut checked = 0;
    for (_, m) in &msgs {
        if let Message::UkfState(u) = m {
            let t = truth[&(u.robot_id, u.stamp_ns)];
            assert_eq!((u.mean.x, u.mean.y, u.mean.theta), (t.x, t.y, t.theta), "{u:?}");
            checked += 1;
        }
    }
    assert!(checked > 50);
}

#[test]
fn delay_compensation_schedule_by_hand() {
    // paper-lab: τ_s = 70 ms, τ_t = 20 ms, τ_c = 10 ms, τ_r = 100 ms.
    // Acquisition lead τ_s + 2τ_t + τ_c + τ_r = 220 ms; commands apply 100 ms early;
    // the first update is at τ_t + 220 ms = 240 ms.
    let cfg = lab(&["run.duration=20"]);
    let (_, msgs) = collect(&cfg, Strategy::Centralized);
    let mut first = None;
    for (log, m) in &msgs {
        match m {
            Message::MeasurementRequest(r) => {
                assert_eq!(r.for_update_at_ns - r.acquire_at_ns, 220_000_000)
            }
            Message::VelocityCommand(c) => {
                assert_eq!(c.effective_at_ns - c.apply_at_ns, 100_000_000);
                // Sent at t_k − τ_t − τ_r so that it arrives before it is applied.
                assert_eq!(c.effective_at_ns - log, 120_000_000);
            }
            Message::TriggerDecision(d) => {
                first.get_or_insert(d.t_ns);
            }
            _ => {}
        }
    }
    assert_eq!(first, Some(240_000_000));
}

#[test]
fn remark_5_updates_too_soon_for_a_measurement_run_on_the_prediction() {
    // A request for t_{k+1} leaves at t_k − τ_t − τ_r and must reach the cameras by
    // t_{k+1} − 220 ms: possible iff t_{k+1} − t_k ≥ τ_s + 2τ_t + τ_c = 120 ms.
    let cfg = lab(&[]);
    let (_, msgs) = collect(&cfg, Strategy::Decentralized);
    let mut short = 0;
    for robot in (0..3).map(RobotId::from_index) {
        let decisions: Vec<_> = msgs
            .iter()
            .filter_map(|(_, m)| match m {
                Message::TriggerDecision(d) if d.robot_ids == [robot] => Some(d.clone()),
                _ => None,
            })
            .collect();
        for w in decisions.windows(2) {
            let gap = w[1].t_ns - w[0].t_ns;
            assert_eq!(w[1].measured, gap >= 120_000_000, "R{robot}: gap {gap} ns at {}", w[1].t_ns);
            short += usize::from(gap < 120_000_000);
        }
    }
    assert!(short > 0, "the scenario must exercise Remark 5");
}

#[test]
fn stc_intervals_are_on_the_grid_and_bounded() {
    for name in ["paper-sim", "paper-lab"] {
        let cfg = config::load(name, &[]).unwrap();
        for s in [Strategy::Centralized, Strategy::Decentralized] {
            let (_, msgs) = collect(&cfg, s);
            for (_, m) in &msgs {
                if let Message::TriggerDecision(d) = m {
                    let gap = d.next_t_ns - d.t_ns;
                    assert_eq!(d.next_t_ns % 10_000_000, 0);
                    assert!((10_000_000..=5_000_000_000).contains(&gap), "{gap}");
                    assert_eq!(d.next_reason == TriggerReason::TMax, gap == 5_000_000_000);
                    let want = if s == Strategy::Decentralized { 1e-4 / 3.0 } else { 1e-4 };
                    assert_eq!(d.threshold, want);
                }
            }
        }
    }
}

#[test]
fn the_papers_trend_holds() {
    // STC needs ≤ 3 % (paper-sim) and ≤ 10 % (paper-lab) of the periodic updates, at a
    // d_RMS of the same magnitude (within a factor of two).
    for (name, limit) in [("paper-sim", 0.03), ("paper-lab", 0.10)] {
        let cfg = config::load(name, &[]).unwrap();
        let results = formlog_core::sim::compare(&cfg, &Strategy::ALL).unwrap();
        let periodic = &results[0].1;
        for (s, m) in &results[1..] {
            let share = m.formation.updates as f64 / periodic.formation.updates as f64;
            assert!(share <= limit, "{name} {s}: {share}");
            let ratio = m.formation.d_rms_m / periodic.formation.d_rms_m;
            assert!((0.5..2.0).contains(&ratio), "{name} {s}: d_RMS ratio {ratio}");
        }
    }
}

#[test]
fn packet_loss_is_survived_and_counted() {
    let cfg = lab(&["world.loss=0.05"]);
    for s in Strategy::ALL {
        let (out, _) = collect(&cfg, s);
        assert!(out.metrics.lost_messages > 0, "{s}");
        assert!(out.metrics.formation.d_rms_m < 2.0, "{s}: {}", out.metrics.formation.d_rms_m);
    }
}
