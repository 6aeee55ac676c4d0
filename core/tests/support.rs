//! What the live-world tests share: the clocks' constants, a sink that keeps every
//! message, a built-in scenario with `--set`s, and a captured log re-executed from a file.

use formlog_core::config::{self, Config};
use formlog_core::recording::{
    reexecute, source, ReplayReport, RunEnd, RunInfo, Session, SessionOptions, Threading,
};
use formlog_core::runtime::Metered;
use formlog_core::schemas::Message;
use formlog_core::{NullSink, Sink, SinkError, Strategy};

/// One millisecond, ns.
pub const MS: u64 = 1_000_000;
/// Unix time of the run's t = 0 (every clock synchronized to it).
pub const UNIX: u64 = 1_800_000_000_000_000_000;

/// Every message with its log and publish times.
#[derive(Default)]
pub struct Log(pub Vec<(u64, u64, Message)>);

impl Sink for Log {
    fn record(&mut self, log: u64, publish: u64, m: &Message) -> Result<(), SinkError> {
        self.0.push((log, publish, m.clone()));
        Ok(())
    }
}

/// The built-in scenario `name` with `sets` applied, as `--set` would.
pub fn scenario_with(name: &str, sets: &[&str]) -> Config {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    config::load(name, &sets).unwrap()
}

/// Writes `log`, a capture of `cfg` by `strategy` that ended at `end`, as a recording and
/// re-executes it: it must be identical. Returns the re-execution's report.
pub fn reexecutes_exactly(
    cfg: &Config,
    strategy: Strategy,
    log: &[(u64, u64, Message)],
    end: RunEnd,
) -> ReplayReport {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("capture.mcap");
    let info = RunInfo::field(cfg, strategy, UNIX);
    let file = std::fs::File::create(&path).unwrap();
    let mut session =
        Session::start(&path, file, cfg, &info, SessionOptions::new(Threading::Direct)).unwrap();
    for (t, p, m) in log {
        session.sink().record(*t, *p, m).unwrap();
    }
    session.finish(end).unwrap();
    let report = reexecute(&source(&path).unwrap(), &mut Metered::new(NullSink)).unwrap();
    assert!(report.identical(), "{strategy}: {:?}", report.first_divergence);
    report
}
