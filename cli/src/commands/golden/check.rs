//! `formlog golden check DIR`: every entry re-recorded into a temporary file and compared
//! with its golden recording; exit 0 all match, 1 any differs, 2 any could not be checked.

use super::report::Outcome;
use super::{each_entry, planned, record_fresh};
use crate::cli::GoldenCheckArgs;
use crate::exit::{Code, InputError};
use formlog_core::golden::{self, Manifest};
use std::path::{Path, PathBuf};

/// Runs the verb.
pub(crate) fn run(a: GoldenCheckArgs) -> anyhow::Result<Code> {
    let manifest = Manifest::load(&a.dir)?;
    let entries = planned(&manifest, &a.names)?;
    if let Some(dir) = a.junit.as_deref().and_then(Path::parent).filter(|d| !d.as_os_str().is_empty()) {
        if !dir.is_dir() {
            return Err(InputError(format!("--junit: {} is not a directory", dir.display())).into());
        }
    }
    let outcomes = each_entry("golden check", &entries, |e, cfg| {
        let verdict = record_fresh(e, cfg, &scratch(&e.name), true)
            .and_then(|fresh| Ok(golden::compare(&manifest.recording(e), &fresh.partial)?));
        Outcome::of(&a.dir, e, verdict)
    });
    let cases: Vec<(&str, &Outcome)> = entries.iter().map(|(e, _)| e.name.as_str()).zip(&outcomes).collect();
    crate::out!("{}", text(&a.dir, &cases))?;
    if let Some(path) = &a.junit {
        let xml = super::junit::render(&a.dir.display().to_string(), &cases);
        crate::files::write_via_partial(path, |p| Ok(std::fs::write(p, xml)?))?;
    }
    verdict(&a.dir, &cases)
}

/// Where the fresh recording of entry `name` is written: a partial file in the temporary
/// directory, never committed, so it is removed when compared, on failure and on a signal.
fn scratch(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("formlog-golden-{}-{name}.mcap", std::process::id()))
}

/// A line per entry, then the details of each that differs or failed, then the counts.
fn text(dir: &Path, cases: &[(&str, &Outcome)]) -> String {
    let w = cases.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
    let mut out = format!("golden check {}: {}\n", dir.display(), super::entries_count(cases.len()));
    for (name, o) in cases {
        out.push_str(&match o {
            Outcome::Pass => format!("  ok     {name}\n"),
            Outcome::Fail { summary, .. } => format!("  FAIL   {name:<w$}  {summary}\n"),
            Outcome::Error(e) => format!("  ERROR  {name:<w$}  {e}\n"),
        });
    }
    for (name, o) in cases {
        if let Outcome::Fail { details, .. } = o {
            out.push_str(&format!("\n{name}:\n{details}"));
        }
    }
    out.push_str(&format!("\n{}\n", counts(cases)));
    out
}

fn counts(cases: &[(&str, &Outcome)]) -> String {
    let n = |f: fn(&Outcome) -> bool| cases.iter().filter(|(_, o)| f(o)).count();
    let (failed, errors) = (n(|o| matches!(o, Outcome::Fail { .. })), n(|o| matches!(o, Outcome::Error(_))));
    let passed = cases.len() - failed - errors;
    let mut out = format!("{passed} of {} entries match, {failed} differ", cases.len());
    if errors > 0 {
        out.push_str(&format!(", {errors} could not be checked"));
    }
    out
}

/// The exit code; an entry that could not be checked is an error (one line, exit 2).
fn verdict(dir: &Path, cases: &[(&str, &Outcome)]) -> anyhow::Result<Code> {
    let first_error = cases.iter().find_map(|(_, o)| if let Outcome::Error(e) = o { Some(e) } else { None });
    if let Some(e) = first_error {
        return Err(
            InputError(format!("golden check {}: {}; first: {e}", dir.display(), counts(cases))).into()
        );
    }
    let all_pass = cases.iter().all(|(_, o)| matches!(o, Outcome::Pass));
    Ok(if all_pass { Code::Ok } else { Code::Different })
}
