//! `formlog golden check | bless | add`: golden-log regression over a golden directory
//! (`golden.toml` and one `NAME.mcap` per entry; formlog_core::golden reads the manifest,
//! records and compares). Entries run in parallel, with a progress line on a terminal;
//! reports come out in manifest order.

mod add;
mod bless;
mod check;
mod junit;
mod report;

use crate::cli::GoldenCommand;
use crate::exit::Code;
use crate::files::{partial_path, PartialOutput, SyncingFile};
use formlog_core::golden::{self, Entry, Manifest};
use formlog_core::Config;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Runs the verb.
pub(crate) fn run(c: GoldenCommand) -> anyhow::Result<Code> {
    match c {
        GoldenCommand::Check(a) => check::run(a),
        GoldenCommand::Bless(a) => bless::run(a),
        GoldenCommand::Add(a) => add::run(a),
    }
}

/// The entries named (all when none) with their configurations, once the limits allow them.
fn planned<'m>(manifest: &'m Manifest, names: &[String]) -> anyhow::Result<Vec<(&'m Entry, Config)>> {
    let entries = manifest.select(names)?;
    let configs = manifest.plan(&entries)?;
    Ok(entries.into_iter().zip(configs).collect())
}

/// `job` on every entry in parallel, with a progress line; results in the entries' order
/// (rayon's indexed collect), so no output depends on which finished first.
fn each_entry<T: Send>(
    what: &str,
    entries: &[(&Entry, Config)],
    job: impl Fn(&Entry, &Config) -> T + Sync,
) -> Vec<T> {
    let bar = crate::output::progress_bar(entries.len() as u64, what, false);
    let out = entries
        .par_iter()
        .map(|(e, cfg)| {
            let r = job(e, cfg);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    out
}

/// A fresh recording under `target.partial`: removed if dropped uncommitted, or on a signal.
struct Fresh {
    output: PartialOutput,
    file: SyncingFile,
    /// Where it is until committed.
    partial: PathBuf,
}

/// Records `entry` into `target.partial` (`force`: an existing target may be replaced).
fn record_fresh(entry: &Entry, cfg: &Config, target: &Path, force: bool) -> anyhow::Result<Fresh> {
    let (output, file) = PartialOutput::create(target, force)?;
    let (mut file, _) = golden::record(entry, cfg, target, file)?;
    // Read back by path next: everything written must be in the file.
    file.sync().map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", target.display()))?;
    Ok(Fresh { output, file, partial: partial_path(target) })
}

/// "1 entry", "5 entries".
fn entries_count(n: usize) -> String {
    if n == 1 {
        "1 entry".into()
    } else {
        format!("{n} entries")
    }
}
