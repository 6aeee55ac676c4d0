//! `formlog golden bless DIR`: the chosen entries re-recorded into their golden recordings
//! (through `NAME.mcap.partial`, renamed over the old one only when complete), printing for
//! each what changed. Refused when `CI` is set: CI compares, it never writes.

use super::report::{summary, Outcome};
use super::{each_entry, entries_count, planned, record_fresh};
use crate::cli::GoldenBlessArgs;
use crate::exit::{Code, InputError};
use formlog_core::golden::{self, Entry, Manifest, Verdict};
use formlog_core::Config;
use formlog_schemas::FORMAT_VERSION;
use std::io::Read;
use std::path::Path;

/// What blessing did to one golden recording.
enum Change {
    /// There was none; it is recorded now.
    New,
    /// The new recording is byte for byte the old one, which is left untouched.
    Unchanged,
    /// Rewritten; how the old one compares with the new (or why it could not be compared).
    Rewritten(Result<Verdict, String>),
}

/// Runs the verb.
pub(crate) fn run(a: GoldenBlessArgs) -> anyhow::Result<Code> {
    if std::env::var_os("CI").is_some() {
        return Err(InputError(
            "golden bless: refused because CI is set: CI checks golden recordings and never rewrites them; \
             bless on your machine after reviewing `formlog golden check`"
                .into(),
        )
        .into());
    }
    let manifest = Manifest::load(&a.dir)?;
    let entries = planned(&manifest, &a.names)?;
    let results = each_entry("golden bless", &entries, |e, cfg| bless_one(&manifest, e, cfg));
    let mut errors = Vec::new();
    crate::outln!("golden bless {}: {}", a.dir.display(), entries_count(entries.len()))?;
    for ((e, _), r) in entries.iter().zip(results) {
        match r {
            Ok(change) => crate::out!("{}", describe(&a.dir, e, &change))?,
            Err(err) => {
                let line = crate::exit::one_line(&err);
                crate::outln!("  ERROR      {}: {line}", e.name)?;
                errors.push(line);
            }
        }
    }
    if let Some(first) = errors.first() {
        let n = errors.len();
        return Err(InputError(format!(
            "golden bless {}: {n} of {} entries could not be blessed; first: {first}",
            a.dir.display(),
            entries.len()
        ))
        .into());
    }
    Ok(Code::Ok)
}

fn bless_one(manifest: &Manifest, e: &Entry, cfg: &Config) -> anyhow::Result<Change> {
    let target = manifest.recording(e);
    let fresh = record_fresh(e, cfg, &target, true)?;
    let change = if !target.exists() {
        Change::New
    } else if same_bytes(&target, &fresh.partial)? {
        Change::Unchanged
    } else {
        // A corrupt golden recording is blessed all the same: saying why is enough.
        Change::Rewritten(golden::compare(&target, &fresh.partial).map_err(|e| crate::exit::causes_line(&e)))
    };
    if !matches!(change, Change::Unchanged) {
        fresh.output.commit(fresh.file)?;
    }
    Ok(change)
}

/// Lines saying what happened to one entry's golden recording.
fn describe(dir: &Path, e: &Entry, change: &Change) -> String {
    let file = format!("{}/{}.mcap", dir.display(), e.name);
    match change {
        Change::New => format!("  new        {}: recorded {file}\n", e.name),
        Change::Unchanged => format!("  unchanged  {}: byte for byte the same; left as it was\n", e.name),
        Change::Rewritten(Ok(Verdict::Match)) => format!(
            "  rewritten  {}: messages, schemas and metadata equal (written by another formlog release)\n",
            e.name
        ),
        Change::Rewritten(Ok(v @ Verdict::Differs { .. })) => {
            let Outcome::Fail { details, .. } = Outcome::of(dir, e, Ok(v.clone())) else {
                unreachable!("a difference is a failure")
            };
            // Under its entry's line, without the advice to bless.
            let details: String =
                details.lines().filter(|l| !l.contains("accept it:")).map(|l| format!("  {l}\n")).collect();
            format!("  rewritten  {}: old against new:\n{details}", e.name)
        }
        Change::Rewritten(Ok(Verdict::OtherFormat { found })) => {
            format!("  upgraded   {}: from format {found} to format {FORMAT_VERSION}\n", e.name)
        }
        Change::Rewritten(Ok(v)) => format!("  rewritten  {}: {}\n", e.name, summary(v)),
        Change::Rewritten(Err(why)) => {
            format!("  rewritten  {}: the old recording could not be compared: {why}\n", e.name)
        }
    }
}

/// True when both files hold the same bytes (read in blocks; lengths compared first).
fn same_bytes(a: &Path, b: &Path) -> anyhow::Result<bool> {
    let open =
        |p: &Path| std::fs::File::open(p).map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", p.display()));
    let (mut fa, mut fb) = (open(a)?, open(b)?);
    if fa.metadata()?.len() != fb.metadata()?.len() {
        return Ok(false);
    }
    let (mut ba, mut bb) = (vec![0u8; 1 << 16], vec![0u8; 1 << 16]);
    loop {
        let n = fa.read(&mut ba)?;
        if n == 0 {
            return Ok(true);
        }
        fb.read_exact(&mut bb[..n])?;
        if ba[..n] != bb[..n] {
            return Ok(false);
        }
    }
}
