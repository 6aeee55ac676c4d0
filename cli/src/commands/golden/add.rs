//! `formlog golden add DIR --name N --scenario S --strategy X`: records a new entry into
//! `DIR/N.mcap` and appends it to `DIR/golden.toml` (both created if missing). The same
//! entry added again, with its recording in place, changes nothing and succeeds.

use super::record_fresh;
use crate::cli::GoldenAddArgs;
use crate::exit::{Code, InputError};
use formlog_core::golden::{append, read_text, scenario_reference};
use formlog_core::golden::{Entry, Manifest, MANIFEST};

/// The first lines of a manifest `add` starts.
const HEADER: &str =
    "# Golden recordings: `formlog golden check DIR` re-records each entry and diffs it with\n\
# NAME.mcap; after reviewing a deliberate change, `formlog golden bless DIR --name NAME`.\n";

/// Runs the verb. A golden directory it had to create is removed again if the entry fails.
pub(crate) fn run(a: GoldenAddArgs) -> anyhow::Result<Code> {
    let created = !a.dir.exists();
    let result = add(&a);
    if result.is_err() && created {
        let _ = std::fs::remove_dir(&a.dir); // only ever an empty directory
    }
    result
}

fn add(a: &GoldenAddArgs) -> anyhow::Result<Code> {
    let existing = read_text(&a.dir.join(MANIFEST))?;
    let text = existing.clone().unwrap_or_else(|| HEADER.to_string());
    let scenario = scenario_reference(&a.dir, &a.scenario)
        .map_err(|why| InputError(format!("--scenario {}: {why}", a.scenario)))?;
    let entry = Entry {
        name: a.name.clone(),
        scenario,
        strategy: a.strategy.into(),
        seed: a.seed,
        set: a.overrides.clone(),
        pins: a.pins.clone(),
    };
    if let Some(text) = &existing {
        // The same entry added again (a script run twice): nothing to do, as `git add`.
        let manifest = Manifest::parse(&a.dir, text)?;
        if manifest.entries.contains(&entry) && manifest.recording(&entry).is_file() {
            crate::outln!(
                "{} is already in {} as given, with its recording; nothing changed",
                entry.name,
                manifest.path.display()
            )?;
            return Ok(Code::Ok);
        }
    }
    let new_text = append(&a.dir, &text, &entry)?;
    let manifest = Manifest::parse(&a.dir, &new_text)?;
    // Before the scenario is read: a path to it may pass through the directory (`DIR/../s.toml`).
    std::fs::create_dir_all(&a.dir)
        .map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", a.dir.display()))?;
    let cfg = manifest.plan(&[&entry])?.remove(0);
    let target = manifest.recording(&entry);
    let fresh = record_fresh(&entry, &cfg, &target, a.force)?;
    fresh.output.commit(fresh.file)?;
    crate::files::write_via_partial(&manifest.path, |p| Ok(std::fs::write(p, &new_text)?))?;
    crate::outln!(
        "added {} to {}: {} on {} (seed {}), recorded {}",
        entry.name,
        manifest.path.display(),
        entry.strategy,
        cfg.name,
        cfg.run.seed,
        target.display()
    )?;
    Ok(Code::Ok)
}
