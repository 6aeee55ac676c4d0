//! `formlog sweep merge DIR... --out DIR`: checks that the shard files are the N shares of
//! one sweep, each once and complete, and writes the results a single run writes.

use super::plan::Sweep;
use super::store::{self, ShardFile};
use super::{bound, results};
use crate::cli::SweepMergeArgs;
use crate::exit::{Code, InputError};
use formlog_core::sim::{PointResult, Shard};
use std::path::PathBuf;

/// Runs `sweep merge`.
pub(crate) fn run(m: SweepMergeArgs) -> anyhow::Result<Code> {
    let max_d_rms = bound(m.max_d_rms)?;
    let files = store::shard_files(&m.shards)?;
    let shards: Vec<(PathBuf, ShardFile)> =
        files.into_iter().map(|f| store::read_shard(&f).map(|s| (f, s))).collect::<anyhow::Result<_>>()?;
    let (first_path, first) = &shards[0];
    let sweep = Sweep::from_json(&first.plan, &first_path.display().to_string())?;
    // Checked before `n` sizes anything.
    let n = Shard::parse(&format!("{}/{}", first.shard.k, first.shard.n))?.n;
    let mut seen: Vec<Option<&PathBuf>> = vec![None; n as usize];
    let mut points: Vec<PointResult> = Vec::new();
    for (path, s) in &shards {
        let name = path.display();
        if s.plan != first.plan || s.plan_sha256 != sweep.sha256 {
            return Err(InputError(format!(
                "{name}: a shard of another sweep than {}",
                first_path.display()
            ))
            .into());
        }
        let shard = Shard::parse(&format!("{}/{}", s.shard.k, s.shard.n))?;
        if shard.n != n {
            return Err(InputError(format!(
                "{name}: shard {}/{}, but {} is one of {n}",
                shard.k,
                shard.n,
                first_path.display()
            ))
            .into());
        }
        let slot = &mut seen[(shard.k - 1) as usize];
        if let Some(other) = slot {
            return Err(InputError(format!(
                "{name}: shard {}/{n} is also {}; give each shard once",
                shard.k,
                other.display()
            ))
            .into());
        }
        *slot = Some(path);
        let want: Vec<u64> = (0..sweep.grid.len()).filter(|&i| shard.owns(i)).collect();
        let have: Vec<u64> = s.points.iter().map(|p| p.index).collect();
        if have != want || s.points.iter().any(|p| p.values != sweep.grid.values(p.index)) {
            return Err(InputError(format!(
                "{name}: does not hold exactly the points of shard {}/{n}",
                shard.k
            ))
            .into());
        }
        points.extend(s.points.iter().cloned());
    }
    let missing: Vec<String> =
        (1..=n).filter(|k| seen[(*k - 1) as usize].is_none()).map(|k| k.to_string()).collect();
    if !missing.is_empty() {
        return Err(InputError(format!(
            "{}: shard {} of {n} missing; merge needs every shard-K-of-{n}.json",
            m.shards.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(" "),
            missing.join(", ")
        ))
        .into());
    }
    points.sort_by_key(|p| p.index);
    let paths = results::write(&m.out, &sweep, &points)?;
    let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
    crate::outln!("merged {n} shards of {} points: wrote {}", sweep.grid.len(), names.join(", "))?;
    crate::out!("{}", results::summary(&sweep, &points, max_d_rms))?;
    Ok(Code::Ok)
}
