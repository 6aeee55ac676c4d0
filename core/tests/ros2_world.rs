//! A capture on a ROS 2 graph, sans IO: `field::ros2::capture` with its `Ros2World` driven
//! against the emulated lab in memory (`field::emulator::ros2_memory`) on one virtual clock
//! — no zenoh, no wall clock — so streaming poses answering requests, a robot that
//! vanishes, a second publisher, a wrong type hash and a lost router are tested
//! deterministically.

use crate::support::{reexecutes_exactly, scenario_with, Log, MS, UNIX};
use formlog_core::config::Config;
use formlog_core::field::ros2::names::{
    self, data_key, dds_type, Attachment, Entity, EntityKind, Qos, TopicInfo,
};
use formlog_core::field::ros2::{await_graph, capture as run_capture, GraphError, Ros2Capture, Ros2Link};
use formlog_core::field::{Ros2InMemory, Scripted};
use formlog_core::recording::RunEnd;
use formlog_core::ros2::live::{encode_pose_stamped, type_hash};
use formlog_core::runtime::{Clock, Metered, Runtime, StopToken, VirtualClock};
use formlog_core::schemas::{Message, Pose2D};
use formlog_core::Strategy;
use std::sync::Arc;
use std::time::Duration;

fn scenario(sets: &[&str]) -> Config {
    scenario_with("ros2-loopback", sets)
}

/// The lab of `cfg` in memory behind the Centre's link, with `script` applied.
fn open(cfg: &Config, clock: &Arc<VirtualClock>, script: impl FnOnce(&mut Ros2InMemory)) -> Ros2Link {
    let mut lab = Ros2InMemory::new(cfg, clock.clone(), UNIX);
    script(&mut lab);
    let ros2 = cfg.field.as_ref().unwrap().ros2.as_ref().unwrap();
    Ros2Link::open(ros2, Box::new(lab), clock.clone(), UNIX).unwrap()
}

/// A whole capture as `formlog capture` runs it: the graph awaited, the run, the stops.
fn capture(
    cfg: &Config,
    strategy: Strategy,
    script: impl FnOnce(&mut Ros2InMemory),
) -> (Ros2Capture, Vec<(u64, u64, Message)>) {
    let clock = Arc::new(VirtualClock::new());
    let mut link = open(cfg, &clock, |lab| {
        lab.start_lab().unwrap();
        script(lab);
    });
    await_graph(&mut link, Duration::from_secs(2), &StopToken::new()).unwrap();
    let mut log = Log::default();
    let mut rt = Runtime::new(clock.clone());
    let c = run_capture(cfg, strategy, link, &mut rt, &mut Metered::new(&mut log));
    (c, log.0)
}

fn count(log: &[(u64, u64, Message)], f: impl Fn(&Message) -> bool) -> usize {
    log.iter().filter(|(_, _, m)| f(m)).count()
}

#[test]
fn every_strategy_captures_on_the_graph_and_re_executes_exactly() {
    for strategy in [Strategy::Periodic, Strategy::Centralized, Strategy::Decentralized] {
        let cfg = scenario(&["run.duration=3"]);
        let (c, log) = capture(&cfg, strategy, |_| {});
        let outcome = c.outcome.as_ref().unwrap();
        assert!(!outcome.interrupted, "{strategy}");
        // Each measurement answers a request, acquired at or after the instant asked for.
        let requests: Vec<_> = log
            .iter()
            .filter_map(|(_, _, m)| match m {
                Message::MeasurementRequest(r) => Some(r.clone()),
                _ => None,
            })
            .collect();
        let (mut measured, mut next_frame) = (0, 0);
        for (t, _, m) in &log {
            if let Message::CameraMeasurement(m) = m {
                let r = requests.iter().find(|r| r.request_id == m.request_id).expect("answers a request");
                assert!(r.robot_ids.contains(&m.robot_id));
                assert!(m.acquired_at_ns >= r.acquire_at_ns, "{strategy}: acquired before asked");
                // A 30 Hz camera: the frame at or after the instant, within one period
                // unless that frame was lost on the channel (world.loss).
                assert!(m.acquired_at_ns < r.acquire_at_ns + 100 * MS, "{strategy}: {m:?} for {r:?}");
                next_frame += usize::from(m.acquired_at_ns < r.acquire_at_ns + 34 * MS);
                assert!(m.acquired_at_ns <= *t, "{strategy}: recorded before acquired");
                measured += 1;
            }
        }
        assert!(measured >= 3, "{strategy}: {measured} measurements");
        assert!(
            next_frame * 10 >= measured * 9,
            "{strategy}: {next_frame} of {measured} from the next frame"
        );
        // Every robot got its stops (10: every 50 ms for 500 ms), last.
        for robot in 1..=3u32 {
            let stops = count(
                &log,
                |m| matches!(m, Message::VelocityCommand(v) if v.stop && v.robot_id.get() == robot),
            );
            assert_eq!(stops, 10, "{strategy}: robot {robot}");
        }
        // The lab applied every command the Centre published (stops included).
        let published = count(&log, |m| matches!(m, Message::VelocityCommand(_)));
        let stats_commands = c.world.link().totals().0;
        assert_eq!(stats_commands, published as u64, "{strategy}");
        // The same messages as a file re-execute exactly.
        reexecutes_exactly(&cfg, strategy, &log, RunEnd::of(outcome));
    }
}

#[test]
fn a_centre_with_no_lab_waits_and_names_every_missing_end() {
    let cfg = scenario(&["run.duration=1"]);
    let clock = Arc::new(VirtualClock::new());
    let mut link = open(&cfg, &clock, |_| {});
    let e = await_graph(&mut link, Duration::from_secs(1), &StopToken::new()).unwrap_err();
    let GraphError::Missing { missing, .. } = &e else { panic!("{e}") };
    assert_eq!(missing.len(), 6, "{e}");
    assert!(
        e.to_string().contains("robot 2: no subscriber on /robot2/cmd_vel (geometry_msgs/msg/Twist)"),
        "{e}"
    );
    assert!(
        e.to_string().contains("robot 3: no publisher on /robot3/pose (geometry_msgs/msg/PoseStamped)"),
        "{e}"
    );
    assert_eq!(link.totals().0, 0, "nothing published");
}

fn stranger_publisher(topic: &str, ros: &str, hash: &str) -> Entity {
    Entity {
        domain: 0,
        zid: "5a".into(),
        node_id: 0,
        entity_id: 1,
        kind: EntityKind::Publisher,
        enclave: String::new(),
        namespace: "/".into(),
        node: "stranger".into(),
        topic: Some(TopicInfo {
            name: topic.into(),
            type_name: dds_type(ros),
            type_hash: hash.into(),
            qos: names::qos(Qos { reliable: true, depth: 10 }),
        }),
    }
}

#[test]
fn a_pose_topic_published_only_under_another_hash_is_named_within_a_second() {
    let cfg = scenario(&["run.duration=1"]);
    let clock = Arc::new(VirtualClock::new());
    // No lab: one stranger publishes /robot1/pose as PoseStamped of another distribution.
    let wrong = stranger_publisher("/robot1/pose", "geometry_msgs/msg/PoseStamped", "RIHS01_00ff");
    let mut link =
        open(&cfg, &clock, |lab| lab.script(0, Scripted::Token { token: wrong.token(), alive: true }));
    let e = await_graph(&mut link, Duration::from_secs(10), &StopToken::new()).unwrap_err();
    assert!(matches!(e, GraphError::Mismatch(_)), "{e}");
    assert!(
        e.to_string().contains("no publisher matched /robot1/pose") && e.to_string().contains("RIHS01_00ff"),
        "{e}"
    );
    let waited = clock_now(&link);
    assert!(waited <= 1_100 * MS, "named after {waited} ns, not at the end of the wait");
}

fn clock_now(link: &Ros2Link) -> u64 {
    link.clock().now_ns()
}

#[test]
fn a_second_publisher_on_a_pose_topic_is_refused_counted_and_recorded() {
    let cfg = scenario(&["run.duration=2"]);
    let hash = type_hash("geometry_msgs/msg/PoseStamped").unwrap();
    let key = data_key(0, "/robot1/pose", &dds_type("geometry_msgs/msg/PoseStamped"), &hash);
    let intruder = stranger_publisher("/robot1/pose", "geometry_msgs/msg/PoseStamped", &hash);
    let (c, log) = capture(&cfg, Strategy::Periodic, |lab| {
        lab.script(500 * MS, Scripted::Token { token: intruder.token(), alive: true });
        for k in 0..20u64 {
            let at = 500 * MS + k * 10 * MS;
            let payload = encode_pose_stamped(UNIX + at, Pose2D { x: 3.0, y: 3.0, theta: 0.0 }, "arena");
            let attachment = Attachment {
                sequence: k as i64 + 1,
                source_unix_ns: (UNIX + at) as i64,
                gid: intruder.gid(),
            };
            lab.script(
                at,
                Scripted::Sample { key: key.clone(), payload, attachment: attachment.encode().to_vec() },
            );
        }
    });
    let refused = c.world.link().rejected().iter().map(|(r, n)| (r.name(), *n)).collect::<Vec<_>>();
    assert_eq!(refused, vec![("second_publisher", 20)]);
    let recorded =
        count(&log, |m| matches!(m, Message::RejectedDatagram(r) if r.reason == "second_publisher"));
    assert!((1..=2).contains(&recorded), "the first of each second recorded: {recorded}");
    // No measurement of robot 1 came from the intruder's (3, 3).
    let fake = count(&log, |m| matches!(m, Message::CameraMeasurement(p) if p.pose.x == 3.0));
    assert_eq!(fake, 0);
}

/// A periodic capture on `link` once its graph is complete, with every notice and its instant.
fn noticed_capture(
    cfg: &Config,
    clock: &Arc<VirtualClock>,
    mut link: Ros2Link,
) -> (Ros2Capture, Vec<(u64, String)>) {
    await_graph(&mut link, Duration::from_secs(2), &StopToken::new()).unwrap();
    let mut notices: Vec<(u64, String)> = Vec::new();
    let clock2 = clock.clone();
    let mut tell = |s: &str| notices.push((clock2.now_ns(), s.to_string()));
    let mut rt = Runtime::new(clock.clone()).noticed_by(&mut tell);
    let c = run_capture(cfg, Strategy::Periodic, link, &mut rt, &mut Metered::new(&mut Log::default()));
    drop(rt);
    (c, notices)
}

#[test]
fn a_robot_that_leaves_the_graph_is_said_at_once() {
    let cfg = scenario(&["run.duration=2"]);
    let clock = Arc::new(VirtualClock::new());
    let link = open(&cfg, &clock, |lab| {
        lab.start_lab().unwrap();
        lab.script(1_000 * MS, Scripted::Vanish(2));
    });
    let (c, notices) = noticed_capture(&cfg, &clock, link);
    assert!(c.outcome.is_ok());
    let said: Vec<_> =
        notices.iter().filter(|(_, s)| s.contains("robot 2") && s.contains("no subscriber left")).collect();
    assert_eq!(said.len(), 1, "{notices:?}");
    assert!(said[0].0 >= 1_000 * MS && said[0].0 <= 1_030 * MS, "said at {} ns", said[0].0);
}

#[test]
fn a_lost_router_is_said_at_once_and_ends_the_capture_after_the_silence_bound() {
    let cfg = scenario(&["run.duration=20"]);
    let clock = Arc::new(VirtualClock::new());
    let link = open(&cfg, &clock, |lab| {
        lab.start_lab().unwrap();
        lab.script(2_000 * MS, Scripted::RouterLost);
    });
    let (c, notices) = noticed_capture(&cfg, &clock, link);
    let lost = notices.iter().find(|(_, s)| s.contains("router is lost")).expect("said");
    assert!(lost.0 >= 2_000 * MS && lost.0 <= 2_030 * MS, "said at {} ns", lost.0);
    let why = c.world.lost_devices.as_deref().expect("the capture ended for it");
    assert!(why.contains("router"), "{why}");
    let end = c.outcome.unwrap().end_ns;
    // The last pose arrived just before 2 s: silent for over 3 s at 5 s (to within a poll).
    assert!((4_950 * MS..5_030 * MS).contains(&end), "ended at {end} ns: 3 s after the last pose");
}
