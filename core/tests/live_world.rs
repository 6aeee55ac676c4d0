//! The capture's world, sans IO: `field::capture` with its `LiveWorld` driven against the
//! emulator in memory (`field::emulator::in_memory`) on one virtual clock — no socket, no
//! wall clock — so late ticks, silent devices, stops and rejected datagrams are tested
//! deterministically.

use crate::support::{reexecutes_exactly, scenario_with, Log, MS, UNIX};
use formlog_core::config::Config;
use formlog_core::field::Emulator;
use formlog_core::field::InMemory;
use formlog_core::field::Link;
use formlog_core::field::WireClock;
use formlog_core::field::{await_devices, capture as run_capture, probe_clocks, Capture};
use formlog_core::runtime::{Metered, Runtime, StopToken, VirtualClock};

use formlog_core::Strategy;
use formlog_schemas::{InputKind, Message};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

fn scenario(sets: &[&str]) -> Config {
    scenario_with("field-loopback", sets)
}

/// The emulated devices of `cfg` behind an in-memory link; `script` adds stalls,
/// injections or a stop before the capture starts.
fn devices(cfg: &Config, clock: &Arc<VirtualClock>) -> InMemory {
    let field = cfg.field.as_ref().unwrap();
    let emulator = Emulator::new(cfg, WireClock::new(UNIX, 0.0, 0.0), 100, None).unwrap();
    let addrs = field.devices().into_iter().map(|(_, a)| a).collect();
    InMemory::new(emulator, clock.clone(), field.centre_addr(), addrs)
}

/// Where the run of a capture started on the virtual clock the script's instants are on:
/// the recording's t = 0 (the origin moved there from `UNIX`).
fn start_of(c: &Capture) -> u64 {
    c.world.link().origin_unix_ns() - UNIX
}

/// A whole capture as `formlog capture` runs it: hellos, clock probe, the run, the stops.
fn capture(
    cfg: &Config,
    strategy: Strategy,
    script: impl FnOnce(&mut InMemory, &StopToken),
) -> (Capture, Vec<(u64, u64, Message)>) {
    let clock = Arc::new(VirtualClock::new());
    let stop = StopToken::new();
    let mut transport = devices(cfg, &clock);
    script(&mut transport, &stop);
    let field = cfg.field.as_ref().unwrap();
    let mut link = Link::over(Box::new(transport), clock.clone(), UNIX, field, 3, None, 42);
    await_devices(&mut link, Duration::from_secs(2), &stop).unwrap();
    probe_clocks(&mut link, 5);
    let mut log = Log::default();
    let mut rt = Runtime::new(clock.clone()).stopped_by(stop);
    let capture = run_capture(cfg, strategy, link, &mut rt, &mut Metered::new(&mut log));
    (capture, log.0)
}

fn commands(log: &[(u64, u64, Message)], robot: u32) -> Vec<(u64, bool)> {
    log.iter()
        .filter_map(|(t, _, m)| match m {
            Message::VelocityCommand(c) if c.robot_id.get() == robot => Some((*t, c.stop)),
            _ => None,
        })
        .collect()
}

#[test]
fn a_capture_on_a_virtual_clock_is_deterministic_and_ends_with_every_robot_stopped() {
    let cfg = scenario(&["run.duration=2"]);
    let (a, log_a) = capture(&cfg, Strategy::Periodic, |_, _| {});
    let (_, log_b) = capture(&cfg, Strategy::Periodic, |_, _| {});
    assert!(log_a == log_b, "the same script gives the same messages, times and order");
    let outcome = a.outcome.unwrap();
    assert!(!outcome.interrupted);
    // Periodic: a decision every Δ = 10 ms from t_0 = start + 240 ms for 2 s.
    assert_eq!(outcome.metrics.formation.updates, 200, "{:?}", outcome.metrics.formation);
    assert!(a.unstopped.is_empty(), "every robot acknowledged its stop");
    for robot in 1..=3 {
        let cmds = commands(&log_a, robot);
        assert_eq!(cmds.last().map(|c| c.1), Some(true), "robot {robot}'s last command is a stop");
    }
    let measured = log_a
        .iter()
        .filter(|(_, _, m)| matches!(m, Message::CentreInput(i) if i.kind == InputKind::Measurement))
        .count();
    assert!(measured > 150, "the cameras answered ({measured} measurements)");
}

#[test]
fn a_late_tick_is_recorded_with_its_lateness_and_runs_every_decision_due() {
    let cfg = scenario(&["run.duration=2"]);
    let (on_time, _) = capture(&cfg, Strategy::Periodic, |_, _| {});
    let (late, log) = capture(&cfg, Strategy::Periodic, |t, _| t.stall(1_000 * MS, 35 * MS));
    let lateness: Vec<u64> = log
        .iter()
        .filter_map(|(_, _, m)| match m {
            Message::CentreInput(i) if i.kind == InputKind::Tick => i.late_ns,
            _ => None,
        })
        .collect();
    let worst = *lateness.iter().max().unwrap();
    // Frozen from 1.000 s to 1.035 s: the first tick due after 1.000 s comes late by 35 ms
    // less how far after 1.000 s it was due (under a Δ).
    assert!((25 * MS..=35 * MS).contains(&worst), "one tick late by the stall less under a Δ: {worst}");
    assert_eq!(
        lateness.iter().filter(|l| **l > 0).count(),
        1,
        "the late tick runs every decision due: {lateness:?}"
    );
    // Caught up: every decision of the run was made, none skipped.
    let decisions: Vec<u64> = log
        .iter()
        .filter_map(|(_, _, m)| match m {
            Message::TriggerDecision(d) => Some(d.t_ns),
            _ => None,
        })
        .collect();
    assert!(decisions.windows(2).all(|w| w[1] == w[0] + 10 * MS), "one decision every Δ, in order");
    assert_eq!(
        late.outcome.unwrap().metrics.formation.updates,
        on_time.outcome.unwrap().metrics.formation.updates
    );
}

#[test]
fn a_silent_robot_is_reported() {
    let cfg = scenario(&["run.duration=3", "field.faults.silent_robot=2", "field.faults.silent_at=0.3"]);
    let (c, _) = capture(&cfg, Strategy::Periodic, |_, _| {});
    assert_eq!(c.world.silent, vec![2], "robot 2 went quiet 2 s before the end");
    assert_eq!(c.unstopped, vec![2], "and so acknowledged no stop");
}

#[test]
fn a_stop_ends_the_run_where_it_came_and_the_robots_are_stopped() {
    let cfg = scenario(&["run.duration=3"]);
    let (c, log) = capture(&cfg, Strategy::Centralized, |t, stop| t.stop_at(1_500 * MS, stop.clone()));
    let s = start_of(&c);
    let outcome = c.outcome.unwrap();
    assert!(outcome.interrupted);
    let start = log
        .iter()
        .find_map(|(t, _, m)| {
            matches!(m, Message::CentreInput(i) if i.kind == InputKind::Start).then_some(*t)
        })
        .unwrap();
    assert!(
        (1_500 * MS - s..1_520 * MS - s).contains(&outcome.end_ns),
        "ends at the stop: {} (start {start})",
        outcome.end_ns
    );
    for robot in 1..=3 {
        let cmds = commands(&log, robot);
        let first_stop = cmds.iter().position(|c| c.1).expect("a stop was sent");
        assert!(cmds[first_stop..].iter().all(|c| c.1), "robot {robot}: nothing but stops after the first");
        assert!(cmds[first_stop].0 >= outcome.end_ns);
    }
}

/// The log less what records the gate's refusals (their samples, and the counts that
/// count them): what the Centre and the devices' traffic made of the run.
fn beyond_the_gate(log: &[(u64, u64, Message)]) -> Vec<(u64, u64, Message)> {
    log.iter()
        .filter(|(_, _, m)| !matches!(m, Message::RejectedDatagram(_) | Message::LinkCounts(_)))
        .cloned()
        .collect()
}

/// The refusals the last `/network/counts` of the log counts.
fn refused_in_the_end(log: &[(u64, u64, Message)]) -> u64 {
    let last = log.iter().rev().find_map(|(_, _, m)| match m {
        Message::LinkCounts(c) => Some(c.refused),
        _ => None,
    });
    last.expect("a capture records its link's counts at the end")
}

#[test]
fn a_strangers_datagram_is_recorded_as_rejected_and_changes_nothing() {
    let cfg = scenario(&["run.duration=2"]);
    let stranger: SocketAddr = "127.0.0.1:9".parse().unwrap();
    let (clean, clean_log) = capture(&cfg, Strategy::Periodic, |_, _| {});
    let (dirty, log) =
        capture(&cfg, Strategy::Periodic, |t, _| t.inject(1_000 * MS, stranger, b"{\"v\":1}".to_vec()));
    let rejected: Vec<_> = log
        .iter()
        .filter_map(|(t, _, m)| match m {
            Message::RejectedDatagram(r) => Some((*t, r.reason.clone(), r.sender.clone())),
            _ => None,
        })
        .collect();
    // Logged when it came, on the run's clock.
    let at = 1_000 * MS - start_of(&dirty);
    assert_eq!(rejected, vec![(at, "unknown_sender".to_string(), stranger.to_string())]);
    assert!(
        beyond_the_gate(&log) == beyond_the_gate(&clean_log),
        "the Centre saw exactly what it saw without the stranger"
    );
    assert_eq!(refused_in_the_end(&log), refused_in_the_end(&clean_log) + 1);
    assert_eq!(dirty.outcome.unwrap().metrics, clean.outcome.unwrap().metrics);
}

/// The last log time of each topic never exceeds the next one's (issue: log times are
/// observations and never go backwards).
fn assert_monotone_per_topic(log: &[(u64, u64, Message)]) {
    let mut last: std::collections::BTreeMap<String, u64> = Default::default();
    for (t, _, m) in log {
        let previous = last.insert(m.topic(), *t).unwrap_or(0);
        assert!(*t >= previous, "{} goes back from {previous} to {t}", m.topic());
    }
}

#[test]
fn a_captures_log_times_are_observed_monotone_and_re_execute_exactly() {
    use formlog_core::recording::RunEnd;

    for strategy in [Strategy::Periodic, Strategy::Centralized, Strategy::Decentralized] {
        let cfg = scenario(&["run.duration=3"]);
        let (c, log) = capture(&cfg, strategy, |_, _| {});
        assert_monotone_per_topic(&log);
        // Every command is logged when it left, so after the input that made it; the
        // modelled instants are in its fields, ahead of the log time.
        let input_times: Vec<u64> =
            log.iter().filter(|(_, _, m)| matches!(m, Message::CentreInput(_))).map(|(t, _, _)| *t).collect();
        for (t, _, m) in &log {
            if let Message::VelocityCommand(v) = m {
                if !v.stop {
                    assert!(v.apply_at_ns > *t, "{strategy}: applied after it left ({v:?} at {t})");
                    assert!(input_times.iter().any(|i| i <= t), "{strategy}: a command before any input");
                }
            }
        }
        // The same messages as a file re-execute exactly.
        let report = reexecutes_exactly(&cfg, strategy, &log, RunEnd::of(&c.outcome.unwrap()));
        // Every output of the Centre was compared (the safety stops are the driver's).
        let outputs = log
            .iter()
            .filter(|(_, _, m)| match m {
                Message::VelocityCommand(v) => !v.stop,
                Message::UkfState(_) | Message::TriggerDecision(_) | Message::Reference(_) => true,
                Message::MeasurementRequest(_) | Message::RejectedInput(_) => true,
                _ => false,
            })
            .count() as u64;
        assert_eq!(report.compared.values().sum::<u64>(), outputs, "{strategy}: {:?}", report.compared);
        assert!(outputs >= 30, "{strategy}: the run made decisions ({outputs} outputs)");
    }
}

#[test]
fn measurements_stamped_outside_the_run_are_refused_as_out_of_range_and_change_nothing() {
    use formlog_core::field::encode;
    use formlog_core::schemas::wire::{Body, Envelope, WIRE_VERSION};
    use formlog_core::schemas::{Pose2D, RobotId};
    let cfg = scenario(&["run.duration=2"]);
    let camera_1 = cfg.field.as_ref().unwrap().devices()[0].1;
    // camera_1's own session (the emulator's 100 + its index), a sequence number far ahead:
    // were it remembered, every genuine datagram of camera_1 after it would be refused.
    let stamped = |seq: u64, acquired_at_ns: u64| {
        let body = Body::Measurement {
            robot_id: RobotId::from_index(0),
            request_id: 1,
            acquired_at_ns,
            pose: Pose2D { x: -2.7, y: -0.21, theta: 0.0 },
        };
        let e = Envelope {
            v: WIRE_VERSION,
            sender: "camera_1".into(),
            session: 100,
            seq,
            sent_at_ns: UNIX,
            body,
        };
        encode(&e, None)
    };
    let (clean_capture, clean) = capture(&cfg, Strategy::Periodic, |_, _| {});
    // The script's clock, on which the run starts at s (the same in every run of this script).
    let s = start_of(&clean_capture);
    let (c, log) = capture(&cfg, Strategy::Periodic, |t, _| {
        // One a second of the run: refusals of one reason are recorded once a second (all
        // counted).
        t.inject(s + 500 * MS, camera_1, stamped(1 << 40, 0)); // before the capture's origin
        t.inject(s + 1_000 * MS, camera_1, stamped(1 << 41, UNIX + 1)); // before the run's start
        t.inject(s + 2_000 * MS, camera_1, stamped(1 << 42, u64::MAX)); // 527 years ahead
    });
    assert_eq!(start_of(&c), s);
    let refused: Vec<(u64, String)> = log
        .iter()
        .filter_map(|(t, _, m)| match m {
            Message::RejectedDatagram(r) => Some((*t, r.reason.clone())),
            _ => None,
        })
        .collect();
    let out_of_range = "out_of_range".to_string();
    assert_eq!(
        refused,
        vec![
            (500 * MS, out_of_range.clone()),
            (1_000 * MS, out_of_range.clone()),
            (2_000 * MS, out_of_range)
        ]
    );
    assert!(beyond_the_gate(&log) == beyond_the_gate(&clean), "the Centre and the gate saw nothing of them");
    assert_eq!(refused_in_the_end(&log), refused_in_the_end(&clean) + 3);
    assert_eq!(
        c.world
            .report(0, &[], &formlog_core::field::realtime::Scheduling::Normal(None), false)
            .rejected
            .total,
        3
    );
}

#[test]
fn a_flood_before_and_during_the_run_is_counted_whole_recorded_at_a_bounded_rate_and_stops_nothing() {
    let cfg = scenario(&["run.duration=2"]);
    let stranger: SocketAddr = "127.0.0.1:9".parse().unwrap();
    let (_, clean) = capture(&cfg, Strategy::Periodic, |_, _| {});
    // 15 000 datagrams over the first 2 s: while the hellos are awaited and the clocks
    // probed (the first 0.1 s), and during the run.
    let (c, log) = capture(&cfg, Strategy::Periodic, |t, _| {
        for i in 0..15_000u64 {
            t.inject(i * 2_000 * MS / 15_000, stranger, b"{\"v\":1}".to_vec());
        }
    });
    let outcome = c.outcome.expect("the run goes on");
    assert!(!outcome.interrupted);
    let recorded: Vec<u64> =
        log.iter().filter_map(|(t, _, m)| matches!(m, Message::RejectedDatagram(_)).then_some(*t)).collect();
    // One unknown_sender kept per second of the Centre's clock: seconds 0 and 1.
    assert_eq!(recorded.iter().map(|t| t / 1_000_000_000).collect::<Vec<_>>(), vec![0, 1], "{recorded:?}");
    let report = c.world.report(0, &[], &formlog_core::field::realtime::Scheduling::Normal(None), false);
    assert_eq!(report.rejected.total, 15_000, "every one counted");
    // The flood moves the start a little (the clock probe ends at another instant: timing
    // is input in a capture), not what the run does.
    let measurements = |log: &[(u64, u64, Message)]| {
        log.iter()
            .filter(|(_, _, m)| matches!(m, Message::CentreInput(i) if i.kind == InputKind::Measurement))
            .count()
    };
    assert_eq!(outcome.metrics.formation.updates, 200);
    assert!(
        measurements(&log).abs_diff(measurements(&clean)) <= 6,
        "{} vs {}",
        measurements(&log),
        measurements(&clean)
    );
    assert!(c.unstopped.is_empty(), "every robot acknowledged its stop");
}

/// The robot's `/robot_N/ack` records: (log time, the ack).
fn acks(log: &[(u64, u64, Message)], robot: u32) -> Vec<(u64, formlog_schemas::CommandAck)> {
    log.iter()
        .filter_map(|(t, _, m)| match m {
            Message::CommandAck(a) if a.robot_id.get() == robot => Some((*t, a.clone())),
            _ => None,
        })
        .collect()
}

#[test]
fn every_command_s_fate_and_every_clock_probe_are_recorded() {
    // Robot 2 falls silent at 1 s: it still moves on what it receives, but acks nothing.
    let cfg = scenario(&["run.duration=2", "field.faults.silent_robot=2", "field.faults.silent_at=1.0"]);
    let (_, log) = capture(&cfg, Strategy::Periodic, |_, _| {});
    for robot in 1..=3 {
        let (sent, acks) = (commands(&log, robot), acks(&log, robot));
        assert_eq!(acks.len(), sent.len(), "robot {robot}: one record per command sent");
        let stops = acks.iter().filter(|(_, a)| a.stop).count();
        assert_eq!(stops, sent.iter().filter(|c| c.1).count(), "robot {robot}: the stops too");
        for (t, a) in &acks {
            match (a.received_at_ns, a.applied_at_ns, a.acked_at_ns) {
                (Some(r), Some(p), Some(at)) => {
                    assert_eq!(*t, at, "logged when the ack arrived");
                    assert!(a.sent_at_ns <= r && r <= at, "sent ≤ received ≤ acked: {a:?}");
                    assert!(p >= r, "applied after it was received: {a:?}");
                }
                (None, None, None) => assert!(*t >= a.sent_at_ns + 1_000 * MS || a.stop || *t >= 2_000 * MS),
                _ => panic!("acked or not, never half: {a:?}"),
            }
        }
        let unacked = acks.iter().filter(|(_, a)| a.acked_at_ns.is_none()).count();
        if robot == 2 {
            // Silent from 1 s on: every later command, the stops included, unacknowledged.
            let late = sent.iter().filter(|c| c.0 > 1_010 * MS).count();
            assert!(unacked >= late && late > 50, "{unacked} unacknowledged, {late} sent after 1 s");
        } else {
            assert_eq!(unacked, 0, "robot {robot} acked everything");
        }
    }
    let probes: Vec<_> = log
        .iter()
        .filter_map(|(_, _, m)| match m {
            Message::ClockSample(c) => Some(c.clone()),
            _ => None,
        })
        .collect();
    let counts: Vec<_> = log
        .iter()
        .filter_map(|(_, _, m)| match m {
            Message::LinkCounts(c) => Some(c.clone()),
            _ => None,
        })
        .collect();
    // Once a second from t = 0 of the run, and at the end.
    assert!(counts.len() >= 3, "{} counts", counts.len());
    let last = counts.last().unwrap();
    let pongs: u64 = last.devices.iter().map(|d| d.pongs).sum();
    assert_eq!(probes.len() as u64, pongs, "every answered ping, the five rounds before the run included");
    assert!(probes.iter().all(|p| p.round_trip_ns >= 0 && p.received_ns >= p.sent_ns));
    let robot_2 = last.devices.iter().find(|d| d.device == "robot_2").unwrap();
    assert!(robot_2.pongs < robot_2.pings, "the silent robot's pings went unanswered: {robot_2:?}");
    assert_eq!(last.received, last.accepted + last.refused);
}

#[test]
fn devices_falling_silent_are_said_at_once_and_all_cameras_silent_ends_the_capture() {
    let cfg = scenario(&["run.duration=10"]);
    let clock = Arc::new(VirtualClock::new());
    let mut transport = devices(&cfg, &clock);
    transport.kill_devices_at(1_000 * MS);
    let field = cfg.field.as_ref().unwrap();
    let mut link = Link::over(Box::new(transport), clock.clone(), UNIX, field, 3, None, 42);
    let stop = StopToken::new();
    await_devices(&mut link, Duration::from_secs(2), &stop).unwrap();
    let mut log = Log::default();
    let mut notices: Vec<(u64, String)> = Vec::new();
    let notice_clock = clock.clone();
    let mut tell =
        |text: &str| notices.push((formlog_core::runtime::Clock::now_ns(&*notice_clock), text.into()));
    let mut rt = Runtime::new(clock.clone()).stopped_by(stop).noticed_by(&mut tell);
    let c = run_capture(&cfg, Strategy::Periodic, link, &mut rt, &mut Metered::new(&mut log));
    drop(rt);
    // Seven devices, each said silent once, just past 1 s of silence: each was last heard
    // within a ping period (250 ms) before the kill at 1 s, and the loop looks every 20 ms.
    assert_eq!(notices.len(), 7, "{notices:?}");
    for (t, text) in &notices {
        assert!(text.contains("silent: nothing heard for 1.0 s"), "{text}");
        assert!((1_750 * MS..2_030 * MS).contains(t), "said at {t}: {text}");
    }
    let why = c.world.lost_devices.clone().expect("the capture gave up");
    assert!(why.starts_with("every camera silent for over 3 s"), "{why}");
    let end = c.outcome.unwrap();
    // Every camera unheard for 3 s: the last heard at most 250 ms before the kill.
    assert!(end.interrupted && (3_750 * MS..4_030 * MS).contains(&end.end_ns), "ends at {}", end.end_ns);
    for robot in 1..=3 {
        let cmds = commands(&log.0, robot);
        assert!(cmds.last().unwrap().1, "robot {robot}: its last command is a stop");
    }
    let silent_counts = log
        .0
        .iter()
        .filter(|(_, _, m)| matches!(m, Message::LinkCounts(l) if l.devices.iter().any(|d| d.silent)))
        .count();
    assert!(silent_counts >= 7, "a count at each device's fall, and the rest: {silent_counts}");
}
