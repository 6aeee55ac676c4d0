//! One entry checked: its run recorded afresh (exactly as `formlog record` records it), then
//! compared with its golden recording: the format version first, then the diff of messages
//! and channel schemas, and the run metadata.

use super::{Entry, GoldenError};
use crate::analysis::diff::{diff, DiffOptions, DiffReport};
use crate::config::Config;
use crate::metrics::RunMetrics;
use crate::recording::inspect::inspect;
use crate::recording::reader::read_run_info;
use crate::recording::{record_simulation, RecordRunError};
use formlog_schemas::FORMAT_VERSION;
use std::io::{Seek, Write};
use std::path::Path;

/// The metadata key that may differ: the release that wrote a file is not its behaviour.
const RELEASE_KEY: &str = "formlog_version";

/// How a fresh recording compares with its golden one.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Every message, channel schema and run metadata key matches.
    Match,
    /// Something differs.
    Differs {
        /// The diff, golden as A and fresh as B; its metadata differences are the ones that
        /// count (every `formlog.run` key but `formlog_version`).
        report: Box<DiffReport>,
        /// The metrics of the golden and the fresh run, when both recordings have them.
        metrics: Option<Box<(RunMetrics, RunMetrics)>>,
    },
    /// The golden recording was written by another log contract; bless to upgrade.
    OtherFormat {
        /// Its format_version.
        found: u32,
    },
    /// There is no golden recording yet.
    Missing,
}

impl Verdict {
    /// True for [`Verdict::Match`].
    pub fn matches(&self) -> bool {
        matches!(self, Verdict::Match)
    }
}

/// Records `entry`'s run of `cfg` into `out` (errors name `path`) and returns the finished
/// writer with the run's metrics.
pub fn record<W: Write + Seek + Send + 'static>(
    entry: &Entry,
    cfg: &Config,
    path: &Path,
    out: W,
) -> Result<(W, RunMetrics), GoldenError> {
    match record_simulation(path, out, cfg, entry.strategy, None) {
        Ok((out, outcome)) => Ok((out, outcome.metrics)),
        Err(RecordRunError::Log(e)) => Err(e.into()),
        Err(RecordRunError::Run(source)) => Err(GoldenError::Run { entry: entry.name.clone(), source }),
    }
}

/// Compares the fresh recording with the golden one.
pub fn compare(golden: &Path, fresh: &Path) -> Result<Verdict, GoldenError> {
    if !golden.exists() {
        return Ok(Verdict::Missing);
    }
    let found = read_run_info(golden)?.format_version;
    if found != FORMAT_VERSION {
        return Ok(Verdict::OtherFormat { found });
    }
    let mut report = diff(golden, fresh, &DiffOptions::default())?;
    report.metadata_differences.retain(|d| d.key != RELEASE_KEY);
    if report.equivalent() && report.metadata_differences.is_empty() {
        return Ok(Verdict::Match);
    }
    let metrics = match (inspect(golden)?.metrics, inspect(fresh)?.metrics) {
        (Some(g), Some(f)) => Some(Box::new((g, f))),
        _ => None,
    };
    Ok(Verdict::Differs { report: Box::new(report), metrics })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::golden::Manifest;
    use std::path::PathBuf;

    fn entry(seed: u64) -> (Manifest, Entry) {
        let text = format!(
            "[[golden]]\nname = \"e\"\nscenario = \"paper-sim\"\nstrategy = \"centralized\"\n\
             seed = {seed}\nset = [\"run.duration=1\"]\n"
        );
        let m = Manifest::parse(Path::new("."), &text).unwrap();
        let e = m.entries[0].clone();
        (m, e)
    }

    fn fresh(dir: &Path, file: &str, seed: u64) -> PathBuf {
        let (m, e) = entry(seed);
        let path = dir.join(file);
        let out = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let (w, metrics) = record(&e, &m.config(&e).unwrap(), &path, out).unwrap();
        drop(w);
        assert!(metrics.formation.updates > 0);
        path
    }

    #[test]
    fn a_run_recorded_twice_matches_and_a_missing_golden_is_said() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (fresh(dir.path(), "a.mcap", 1), fresh(dir.path(), "b.mcap", 1));
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert_eq!(compare(&a, &b).unwrap(), Verdict::Match);
        assert_eq!(compare(&dir.path().join("none.mcap"), &b).unwrap(), Verdict::Missing);
    }

    #[test]
    fn another_seed_differs_in_metadata_alone() {
        // paper-sim has no noise, so the seed changes no message: only `formlog.run` says it.
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (fresh(dir.path(), "a.mcap", 1), fresh(dir.path(), "b.mcap", 2));
        let Verdict::Differs { report, metrics } = compare(&a, &b).unwrap() else { panic!("must differ") };
        let keys: Vec<&str> = report.metadata_differences.iter().map(|d| d.key.as_str()).collect();
        assert_eq!(keys, vec!["scenario", "seed"]);
        assert!(report.first_divergence.is_none() && report.schema_differences.is_empty());
        let (g, f) = *metrics.unwrap();
        assert_eq!(g, f);
    }
}
