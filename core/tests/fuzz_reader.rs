//! Seeded fuzzing of the reader path: random truncations and byte mutations of a real
//! recording must never panic or abort `inspect`, the streaming reader or `recover`, and
//! whatever `recover` writes must itself read back cleanly.

use formlog_core::config;
use formlog_core::recording::record_simulation;
use formlog_core::recording::RecordingReader;
use formlog_core::recording::{inspect, recover};
use formlog_core::Strategy as Trigger;
use proptest::prelude::*;
use std::io::Cursor;
use std::path::Path;
use std::sync::OnceLock;

fn recording() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let cfg = config::load("paper-lab", &["run.duration=3".into()]).unwrap();
        let path = std::path::Path::new("fuzz.mcap");
        record_simulation(path, Cursor::new(Vec::new()), &cfg, Trigger::Centralized, None)
            .unwrap()
            .0
            .into_inner()
    })
}

fn read_all(path: &std::path::Path) -> Result<u64, formlog_core::recording::LogError> {
    let mut r = RecordingReader::open(path)?;
    let mut n = 0;
    while let Some(item) = r.next() {
        item?;
        n += 1;
    }
    Ok(n)
}

#[derive(Debug, Clone)]
enum Mutation {
    Truncate(usize),
    Flip(Vec<(usize, u8)>),
    Overwrite(usize, u64),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let len = recording().len();
    prop_oneof![
        (0..len).prop_map(Mutation::Truncate),
        prop::collection::vec((0..len, 1u8..=255), 1..8).prop_map(Mutation::Flip),
        (0..len.saturating_sub(8), any::<u64>()).prop_map(|(at, v)| Mutation::Overwrite(at, v)),
    ]
}

fn apply(m: &Mutation) -> Vec<u8> {
    let mut b = recording().to_vec();
    match m {
        Mutation::Truncate(at) => b.truncate(*at),
        Mutation::Flip(flips) => flips.iter().for_each(|(at, x)| b[*at] ^= x),
        Mutation::Overwrite(at, v) => b[*at..*at + 8].copy_from_slice(&v.to_le_bytes()),
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 300,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0xf022_1e55),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]
    #[test]
    fn mutated_recordings_never_panic(m in mutation()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.mcap");
        std::fs::write(&path, apply(&m)).unwrap();
        let _ = inspect(&path);
        let _ = read_all(&path);
        if let Ok((report, out)) = recover(&path, Cursor::new(Vec::new()), Path::new("out.mcap")) {
            let fixed = dir.path().join("fixed.mcap");
            std::fs::write(&fixed, out.into_inner()).unwrap();
            let n = read_all(&fixed);
            prop_assert!(n.is_ok(), "recovered file unreadable: {:?}", n);
            prop_assert!(report.recovered_messages <= 100_000);
        }
    }
}

#[test]
fn the_unmutated_recording_reads_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("ok.mcap");
    std::fs::write(&path, recording()).unwrap();
    let i = inspect(&path).unwrap();
    assert!(i.from_summary && i.run.is_some() && i.end.is_some());
    assert!(read_all(&path).unwrap() >= i.message_count);
    let (report, _) = recover(&path, Cursor::new(Vec::new()), Path::new("out.mcap")).unwrap();
    assert!(report.lossless());
    assert_eq!(report.recovered_messages, i.message_count);
}
