//! A disk that refuses a write mid-run (no space left, an I/O error), under every recorder
//! threading: the run stops with the OS reason as a typed [`WriteFailed`], nothing panics,
//! and what reached the file before the failure is whole chunks that `recover` salvages:
//! exactly the first messages of the same run recorded on a disk with room.

use formlog_core::recording::{
    recover, RecordRunError, RunEnd, RunInfo, Session, SessionOptions, Threading, BATCH,
};
use formlog_core::runtime::Runtime;
use formlog_core::{config, Strategy, WriteFailed};
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::sync::{Arc, Mutex};

/// A file on a disk with `room` bytes: a write past it fails with `errno` (what the
/// kernel says), after writing what fits, as a full file system does. The bytes are shared,
/// so the test reads what reached the "disk" after the recorder dropped its writer.
#[derive(Clone)]
struct Disk {
    bytes: Arc<Mutex<Cursor<Vec<u8>>>>,
    room: u64,
    errno: i32,
}

impl Write for Disk {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut c = self.bytes.lock().unwrap();
        let fits = self.room.saturating_sub(c.position()).min(buf.len() as u64) as usize;
        if fits == 0 && !buf.is_empty() {
            return Err(std::io::Error::from_raw_os_error(self.errno));
        }
        c.write(&buf[..fits])
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for Disk {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.bytes.lock().unwrap().seek(pos)
    }
}

fn cfg() -> config::Config {
    config::load("paper-lab", &["run.duration=20".into()]).unwrap()
}

/// Records the periodic run of [`cfg`] into `disk` with `threading`: the error it stopped
/// with, from the run or from finishing it.
fn record(disk: Disk, threading: Threading) -> Result<(), RecordRunError> {
    let cfg = cfg();
    let info = RunInfo::simulation(&cfg, Strategy::Periodic);
    let mut session = Session::start("run.mcap", disk, &cfg, &info, SessionOptions::new(threading))?;
    let ran = formlog_core::sim::run_on(&cfg, Strategy::Periodic, &mut Runtime::simulated(), session.sink());
    let finished = session.finish(RunEnd::at(0, ran.is_err()));
    ran?;
    finished.map(drop)
}

/// Messages of an MCAP file as (topic, log time, data), read with the mcap crate.
fn messages(bytes: &[u8]) -> Vec<(String, u64, Vec<u8>)> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

#[test]
fn a_refused_write_stops_the_run_with_its_os_reason_and_leaves_whole_chunks() {
    let whole = Disk { bytes: Default::default(), room: u64::MAX, errno: 0 };
    record(whole.clone(), Threading::Direct).expect("room for everything");
    let all = messages(whole.bytes.lock().unwrap().get_ref());
    let threadings =
        [Threading::Direct, Threading::Pipelined { batch: BATCH }, Threading::Queued { capacity: 100_000 }];
    let dir = tempfile::tempdir().unwrap();
    for (errno, reason) in [(libc::ENOSPC, "No space left on device"), (libc::EIO, "Input/output error")] {
        for threading in threadings {
            // Room for the header and a few seconds' chunks of a 20 s periodic run.
            let disk = Disk { bytes: Default::default(), room: 300_000, errno };
            let err = record(disk.clone(), threading).expect_err("the disk fills");
            let what = format!("{threading:?}, errno {errno}");
            let written = WriteFailed::find(&err).unwrap_or_else(|| panic!("{what}: {err:?}"));
            assert_eq!(written.0.raw_os_error(), Some(errno), "{what}");
            assert_eq!(err.to_string(), "run.mcap: cannot write", "{what}");
            assert!(written.to_string().starts_with(reason), "{what}: {written}");
            // What reached the disk: whole chunks, then a cut one.
            let partial = dir.path().join("run.mcap.partial");
            std::fs::write(&partial, disk.bytes.lock().unwrap().get_ref()).unwrap();
            let fixed_path = dir.path().join("fixed.mcap");
            let fixed = std::fs::File::create(&fixed_path).unwrap();
            let (report, mut fixed) = recover(&partial, fixed, &fixed_path).unwrap();
            fixed.flush().unwrap();
            assert!(report.truncated_at_byte.is_some(), "{what}: {report:?}");
            let salvaged = messages(&std::fs::read(&fixed_path).unwrap());
            assert_eq!(salvaged.len() as u64, report.recovered_messages, "{what}");
            // More than the first second's chunk, fewer than the run: then exactly its start.
            assert!(salvaged.len() > 1000 && salvaged.len() < all.len(), "{what}: {}", salvaged.len());
            assert!(salvaged[..] == all[..salvaged.len()], "{what}: the salvage is the run's first messages");
        }
    }
}
