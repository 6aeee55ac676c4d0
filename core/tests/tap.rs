//! The recorder's tap sees exactly what the file holds: every channel with its schema
//! bytes, every message with its log time and bytes, in file order; and tapping changes
//! nothing in the file.

use formlog_core::config;
use formlog_core::recording::RunInfo;
use formlog_core::recording::Tap;
use formlog_core::recording::{RunEnd, Session, SessionOptions, Threading};
use formlog_core::runtime::Runtime;
use formlog_core::sim::run_on;
use formlog_core::Strategy;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::sync::{Arc, Mutex};

#[derive(Default)]
struct Seen {
    /// Channel id → (topic, schema name, schema bytes).
    channels: BTreeMap<u16, (String, String, Vec<u8>)>,
    /// (topic, log time, bytes) in the order written.
    messages: Vec<(String, u64, Vec<u8>)>,
    /// A message on a channel the tap was not told of first.
    unannounced: usize,
}

struct Collect(Arc<Mutex<Seen>>);

impl Tap for Collect {
    fn channel(&mut self, id: u16, topic: &str, schema: &str, schema_data: &[u8]) {
        let mut s = self.0.lock().unwrap();
        s.channels.insert(id, (topic.into(), schema.into(), schema_data.to_vec()));
    }
    fn message(&mut self, id: u16, log_time_ns: u64, data: &[u8]) {
        let mut s = self.0.lock().unwrap();
        match s.channels.get(&id).map(|c| c.0.clone()) {
            Some(topic) => s.messages.push((topic, log_time_ns, data.to_vec())),
            None => s.unannounced += 1,
        }
    }
}

fn record(tap: Option<Box<dyn Tap>>) -> Vec<u8> {
    let cfg = config::load("paper-lab", &["run.duration=2".into()]).unwrap();
    let info = RunInfo::simulation(&cfg, Strategy::Centralized);
    let options = SessionOptions::new(Threading::Direct).tapped(tap);
    let mut session = Session::start("tap.mcap", Cursor::new(Vec::new()), &cfg, &info, options).unwrap();
    let out = run_on(&cfg, Strategy::Centralized, &mut Runtime::simulated(), session.sink()).unwrap();
    session.finish(RunEnd::of(&out)).unwrap().file.into_inner()
}

#[test]
fn the_tap_sees_the_files_channels_schemas_and_message_bytes() {
    let seen = Arc::new(Mutex::new(Seen::default()));
    let bytes = record(Some(Box::new(Collect(Arc::clone(&seen)))));
    let seen = seen.lock().unwrap();
    assert_eq!(seen.unannounced, 0);
    let mut from_file = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        let (topic, name, data) = &seen.channels[&m.channel.id];
        assert_eq!((topic, name), (&m.channel.topic, &schema.name));
        assert_eq!(data[..], schema.data[..], "{topic}: schema bytes");
        from_file.push((m.channel.topic.clone(), m.log_time, m.data.into_owned()));
    }
    // The file has /viz/* and the formlog topics; the tap saw every one of their messages.
    assert!(from_file.iter().any(|m| m.0 == "/viz/truth"));
    assert!(from_file.iter().any(|m| m.0 == "/centre/trigger"));
    assert_eq!(seen.messages.len(), from_file.len());
    assert!(seen.messages == from_file, "the tap's messages differ from the file's");
}

#[test]
fn a_tapped_recording_is_byte_identical_to_an_untapped_one() {
    let seen = Arc::new(Mutex::new(Seen::default()));
    assert!(record(Some(Box::new(Collect(seen)))) == record(None));
}

/// A field recording has no true poses: `/viz/estimate` and `/viz/reference` are written
/// from the latest UKF state and reference of each robot, at most every 100 ms of log time.
#[test]
fn a_field_recording_views_the_estimates_and_references() {
    use formlog_core::Sink;
    use formlog_schemas::{Message, Pose2D, Reference, ReferenceState, RobotId, UkfPhase, UkfState};
    let cfg = config::load("field-loopback", &[]).unwrap();
    let info = RunInfo::field(&cfg, Strategy::Periodic, 1);
    let options = SessionOptions::new(Threading::Direct);
    let mut session = Session::start("f.mcap", Cursor::new(Vec::new()), &cfg, &info, options).unwrap();
    let ukf = |n: usize, x: f64| {
        let mean = Pose2D { x, y: 0.0, theta: 0.0 };
        let robot_id = RobotId::from_index(n);
        Message::UkfState(UkfState {
            robot_id,
            stamp_ns: 0,
            phase: UkfPhase::Predict,
            mean,
            covariance: [0.0; 9],
            fallback: false,
        })
    };
    let reference = |n: usize, y: f64| {
        let reference = ReferenceState { x: 0.0, y, theta: 0.5, v: 0.1, omega: 0.0 };
        Message::Reference(Reference { robot_id: RobotId::from_index(n), stamp_ns: 0, reference })
    };
    // t = 0: robots 1 and 2 only (no view: not every robot is known); 50 ms: robot 3;
    // 120 ms: a newer estimate of robot 1, and the first view is written then.
    for (t, m) in [(0, ukf(0, 1.0)), (0, reference(0, 1.0)), (0, ukf(1, 2.0)), (0, reference(1, 2.0))] {
        session.sink().record(t, t, &m).unwrap();
    }
    for (t, m) in [(50_000_000, ukf(2, 3.0)), (50_000_000, reference(2, 3.0)), (120_000_000, ukf(0, 1.5))] {
        session.sink().record(t, t, &m).unwrap();
    }
    let out = session.finish(RunEnd::at(120_000_000, false)).unwrap().file.into_inner();
    let views: Vec<(String, u64, serde_json::Value)> = mcap::MessageStream::new(&out)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.starts_with("/viz/"))
        .map(|m| (m.channel.topic.clone(), m.log_time, serde_json::from_slice(&m.data).unwrap()))
        .collect();
    let xy = |v: &serde_json::Value| -> Vec<(f64, f64)> {
        let poses = v["poses"].as_array().unwrap();
        poses
            .iter()
            .map(|p| (p["position"]["x"].as_f64().unwrap(), p["position"]["y"].as_f64().unwrap()))
            .collect()
    };
    let topics: Vec<(&str, u64)> = views.iter().map(|v| (v.0.as_str(), v.1)).collect();
    assert_eq!(topics, [("/viz/estimate", 120_000_000), ("/viz/reference", 120_000_000)]);
    assert_eq!(xy(&views[0].2), [(1.5, 0.0), (2.0, 0.0), (3.0, 0.0)]);
    assert_eq!(xy(&views[1].2), [(0.0, 1.0), (0.0, 2.0), (0.0, 3.0)]);
    assert_eq!(views[0].2["frame_id"], "arena");
}
