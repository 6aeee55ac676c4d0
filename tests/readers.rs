//! End-to-end tests of reading bad or unusual files (hardening issue §5, "Readers that
//! tell the truth"), and `cat --start` past the end (§7): the real binary.

use crate::common;
use common::*;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Output;

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn one_line(o: &Output) -> String {
    let err = stderr(o);
    assert_eq!(err.lines().count(), 1, "one line expected: {err:?}");
    err
}

/// The verbs that read a recording, each given `f`; `out` names a file they may write.
fn reading_verbs(f: &Path, out: &Path) -> Vec<Vec<String>> {
    let (f, out) = (s(f).to_string(), s(out).to_string());
    let v = |a: &[&str]| a.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    vec![
        v(&["info", &f]),
        v(&["info", &f, "--json"]),
        v(&["cat", &f]),
        v(&["cat", &f, "--format", "csv"]),
        v(&["replay", &f]),
        v(&["diff", &f, &f]),
        v(&["plot", &f, "--out", &out]),
    ]
}

#[test]
fn files_of_8_to_36_bytes_are_truncated_for_every_verb() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=2"]);
    let bytes = std::fs::read(&src).unwrap();
    for n in [8, 9, 20, 36] {
        let f = dir.path().join(format!("cut{n}.mcap"));
        std::fs::write(&f, &bytes[..n]).unwrap();
        let mut verbs = reading_verbs(&f, &dir.path().join("figs"));
        verbs.push(vec!["compare".into(), s(&f).into()]);
        for args in verbs {
            let o = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
            assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
            let err = one_line(&o);
            assert!(err.starts_with(&format!("formlog: {}: truncated MCAP", f.display())), "{args:?}: {err}");
        }
        // Nothing to salvage: an error, and no output left.
        let fixed = dir.path().join("fixed.mcap");
        let o = run(&["recover", s(&f), "--out", s(&fixed)]);
        assert_eq!(o.status.code(), Some(2), "{n}: {}", stderr(&o));
        assert!(!fixed.exists());
    }
}

/// An MCAP without formlog metadata: one `json` channel `/x` with these payloads.
fn json_channel_file(path: &Path, payloads: &[&[u8]]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let ch = w.add_channel(0, "/x", "json", &BTreeMap::new()).unwrap();
    for (i, p) in payloads.iter().enumerate() {
        let t = i as u64 * 1_000;
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32 + 1,
            log_time: t,
            publish_time: t,
        };
        w.write_to_known_channel(&h, p).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn cat_ndjson_keeps_one_object_per_line_and_refuses_non_json_payloads() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("x.mcap");
    json_channel_file(&f, &[b"{\"a\":\n 1}", b"{\"b\": [1,\r\n2], \"s\": \"x\\ny\"}"]);
    let o = run(&["cat", s(&f)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let lines: Vec<Value> = stdout(&o)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l:?}")))
        .collect();
    let messages: Vec<&Value> = lines.iter().map(|l| &l["message"]).collect();
    assert_eq!(messages, [&serde_json::json!({"a": 1}), &serde_json::json!({"b": [1, 2], "s": "x\ny"})]);

    let bad = dir.path().join("bad.mcap");
    json_channel_file(&bad, &[b"{\"a\":1}", b"not json"]);
    let o = run(&["cat", s(&bad)]);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
    let err = one_line(&o);
    assert!(err.contains(&format!("{}: the message on /x at 1000 ns is not JSON", bad.display())), "{err}");
    assert!(!stdout(&o).contains("not json"), "the bytes are not passed through");
}

/// Messages as (topic, log time, sequence, payload), in file order.
fn sequenced(path: &Path) -> Vec<(String, u64, u32, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.sequence, m.data.into_owned())
        })
        .collect()
}

#[test]
fn recover_reads_an_lz4_compressed_recording() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=3"]);
    let lz4 = dir.path().join("lz4.mcap");
    let bytes = std::fs::read(&src).unwrap();
    let file = std::io::BufWriter::new(std::fs::File::create(&lz4).unwrap());
    let mut w = mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)).create(file).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&["recover", s(&lz4), "--out", s(&fixed), "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(json(&o)["chunks_corrupt"], 0);
    assert_eq!(sequenced(&fixed), sequenced(&src));
}

#[test]
fn recover_keeps_the_original_sequence_numbers_after_a_lost_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let src = record(dir.path(), "src.mcap", &["--set", "run.duration=4"]);
    let mut bytes = std::fs::read(&src).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let chunk = &summary.chunk_indexes[1];
    // A byte in the middle of the second chunk's compressed records.
    bytes[(chunk.chunk_start_offset + chunk.chunk_length / 2) as usize] ^= 0xff;
    let broken = dir.path().join("broken.mcap");
    std::fs::write(&broken, &bytes).unwrap();
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&["recover", s(&broken), "--out", s(&fixed), "--json"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let report = json(&o);
    assert_eq!(report["chunks_corrupt"], 1);
    let original = sequenced(&src);
    let salvaged = sequenced(&fixed);
    assert_eq!(salvaged.len() as u64 + report["lost_messages"].as_u64().unwrap(), original.len() as u64);
    // Every salvaged message carries its original sequence number...
    let known: BTreeSet<&(String, u64, u32, Vec<u8>)> = original.iter().collect();
    for m in &salvaged {
        assert!(known.contains(m), "{} at {} has sequence {}, not its original", m.0, m.1, m.2);
    }
    // ...so the lost chunk shows as a gap in the truth samples, which every chunk holds.
    let seqs: Vec<u32> = salvaged.iter().filter(|m| m.0 == "/robot_1/truth").map(|m| m.2).collect();
    assert!(seqs.windows(2).any(|w| w[1] > w[0] + 1), "no gap in {seqs:?}");
}

/// `a` and then `tail` in one file.
fn concatenated(dir: &Path, name: &str, a: &Path, tail: &[u8]) -> PathBuf {
    let f = dir.join(name);
    std::fs::write(&f, [std::fs::read(a).unwrap(), tail.to_vec()].concat()).unwrap();
    f
}

#[test]
fn two_concatenated_recordings_or_trailing_bytes_are_reported_by_every_verb() {
    let dir = tempfile::tempdir().unwrap();
    let a = record(dir.path(), "a.mcap", &["--set", "run.duration=2"]);
    let b = record(dir.path(), "b.mcap", &["--set", "run.duration=3", "--seed", "2"]);
    let b_bytes = std::fs::read(&b).unwrap();
    let a_len = std::fs::metadata(&a).unwrap().len();
    let cases = [
        concatenated(dir.path(), "ab.mcap", &a, &b_bytes),
        concatenated(dir.path(), "aa.mcap", &a, &std::fs::read(&a).unwrap()),
        concatenated(dir.path(), "junk.mcap", &a, b"trailing junk"),
    ];
    for (n, f) in cases.iter().enumerate() {
        let mut verbs = reading_verbs(f, &dir.path().join("figs"));
        // compare and replay --strategy use only the recording's world, yet refuse a file
        // that is not whole as the other verbs do.
        verbs.push(vec!["compare".into(), s(f).into(), "--set".into(), "run.duration=2".into()]);
        let cf = dir.path().join(format!("cf{n}.mcap"));
        verbs.push(vec![
            "replay".into(),
            s(f).into(),
            "--strategy".into(),
            "periodic".into(),
            "--out".into(),
            s(&cf).into(),
        ]);
        for args in verbs {
            let o = run(&args.iter().map(String::as_str).collect::<Vec<_>>());
            assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
            let err = one_line(&o);
            let expected =
                format!("formlog: {}: corrupt MCAP (data after the end of the recording", f.display());
            assert!(err.starts_with(&expected), "{args:?}: {err}");
        }
        let fixed = dir.path().join("fixed.mcap");
        let o = run(&["recover", s(f), "--out", s(&fixed), "--force", "--json"]);
        assert_eq!(o.status.code(), Some(3), "{}: {}", f.display(), stderr(&o));
        let report = json(&o);
        let f_len = std::fs::metadata(f).unwrap().len();
        assert_eq!(report["trailing_at_byte"], a_len, "{}", f.display());
        assert_eq!(report["trailing_bytes"], f_len - a_len, "{}", f.display());
        // The first recording, whole.
        assert_eq!(sequenced(&fixed), sequenced(&a), "{}", f.display());
    }
    let fixed = dir.path().join("fixed.mcap");
    let o = run(&["recover", s(&cases[0]), "--out", s(&fixed), "--force"]);
    let text = stdout(&o);
    assert!(
        text.contains(&format!(
            "lost: {} bytes after the end of the recording at byte {a_len}",
            b_bytes.len()
        )),
        "{text}"
    );
    assert!(!text.contains("nothing lost"), "{text}");
}

#[test]
fn cat_start_after_the_end_is_an_error_naming_the_duration() {
    let dir = tempfile::tempdir().unwrap();
    // 2 s from the first update at 0.24 s, truth every Δ = 10 ms from 0: the last truth
    // sample is at 2.23 s.
    let f = record(dir.path(), "run.mcap", &["--set", "run.duration=2"]);
    let o = run(&["cat", s(&f), "--start", "70"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(stdout(&o), "");
    let err = one_line(&o);
    assert!(err.contains("--start 70: after the end of"), "{err}");
    assert!(err.contains("span 2.230 s"), "{err}");
    // At the last message itself: its messages, exit 0.
    let o = run(&["cat", s(&f), "--start", "2.23", "--topic", "/robot_1/truth"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stdout(&o).lines().count(), 1);
}

#[test]
fn cat_ndjson_writes_every_line_before_a_bad_payload_and_none_after() {
    // Past one hand-over batch (1024 lines) of the checking thread: the bad payload at index
    // 1500 stops the output after exactly the 1500 lines before it.
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("x.mcap");
    let good = b"{\"a\":1}".as_slice();
    let mut payloads = vec![good; 2500];
    // A raw newline inside a string is not JSON, though dropping it would make it so: the
    // check reads the payload as recorded.
    payloads[1500] = b"{\"s\":\"a\nb\"}";
    json_channel_file(&f, &payloads);
    let o = run(&["cat", s(&f)]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = one_line(&o);
    assert!(err.contains("the message on /x at 1500000 ns is not JSON"), "{err}");
    let out = stdout(&o);
    assert_eq!(out.lines().count(), 1500);
    assert!(out.lines().all(|l| l.ends_with("\"message\":{\"a\":1}}")), "only the good lines");
    assert!(out.ends_with("\"log_time_ns\":1499000,\"message\":{\"a\":1}}\n"));
}

#[test]
fn cat_of_a_cut_recording_prints_every_message_before_the_damage_then_fails() {
    let dir = tempfile::tempdir().unwrap();
    // Centralized, 3 s: fewer messages before the cut than cat hands its writer in a batch.
    let whole = record(dir.path(), "whole.mcap", &["--strategy", "centralized", "--set", "run.duration=3"]);
    let bytes = std::fs::read(&whole).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let all = stdout(&run(&["cat", whole.to_str().unwrap()]));
    let o = run(&["cat", cut.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let printed = stdout(&o);
    let (n, of) = (printed.lines().count(), all.lines().count());
    // Two thirds of the file is well past its first chunks, and short of its last.
    assert!(n > of / 3 && n < of, "{n} of {of} lines printed");
    assert!(all.starts_with(&printed), "the lines printed are the whole file's first {n}");
}
