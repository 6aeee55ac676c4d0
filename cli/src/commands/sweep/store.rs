//! The files of a sweep directory: one file per finished point (`points/NNNNNN.json`, so
//! a rerun resumes where a killed one stopped) and the shard files of a split sweep
//! (`shard-K-of-N.json`). Every file is written whole under a temporary name and renamed.

use super::plan::Sweep;
use crate::exit::InputError;
use crate::files::write_via_partial;
use formlog_core::sim::{PointResult, Shard};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A finished point, tied to its sweep.
#[derive(Serialize, Deserialize)]
struct PointFile {
    plan_sha256: String,
    point: PointResult,
}

/// A shard's points, with the sweep they belong to.
#[derive(Serialize, Deserialize)]
pub(crate) struct ShardFile {
    /// The sweep.
    pub(crate) plan: Value,
    /// Its SHA-256.
    pub(crate) plan_sha256: String,
    /// Which share of the points.
    pub(crate) shard: ShardId,
    /// Its points, by index.
    pub(crate) points: Vec<PointResult>,
}

/// K of N.
#[derive(Serialize, Deserialize, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ShardId {
    /// 1-based.
    pub(crate) k: u64,
    /// Number of shards.
    pub(crate) n: u64,
}

/// Creates `dir` (and its `points/`) if missing.
pub(crate) fn create_dir(dir: &Path) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(InputError(format!(
            "{}: exists and is not a directory; --out takes a directory",
            dir.display()
        ))
        .into());
    }
    std::fs::create_dir_all(dir.join("points"))
        .map_err(|e| InputError(format!("{}: cannot create directory: {e}", dir.display())))?;
    Ok(())
}

fn point_path(dir: &Path, index: u64) -> PathBuf {
    dir.join("points").join(format!("{index:06}.json"))
}

/// Point `index` of `sweep` if a previous run finished it; a point file of another sweep
/// or that does not read is refused (deleting it recomputes the point).
pub(crate) fn load_point(dir: &Path, sweep: &Sweep, index: u64) -> anyhow::Result<Option<PointResult>> {
    let path = point_path(dir, index);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(InputError(format!("{}: cannot read: {e}", path.display())).into()),
    };
    let refuse = |why: &str| {
        InputError(format!(
            "{}: {why}; use another --out, or delete {} to start this sweep afresh",
            path.display(),
            dir.join("points").display()
        ))
    };
    let file: PointFile = serde_json::from_slice(&bytes).map_err(|_| refuse("not a sweep point file"))?;
    if file.plan_sha256 != sweep.sha256 {
        return Err(refuse(
            "a point of another sweep (other scenario, grid, strategies, runs or formlog version)",
        )
        .into());
    }
    let p = file.point;
    let names: Vec<&str> = p.rows.iter().map(|r| r.strategy.as_str()).collect();
    let want: Vec<&str> = sweep.study.strategies.iter().map(|s| s.name()).collect();
    if p.index != index || p.values != sweep.grid.values(index) || names != want {
        return Err(refuse("does not hold the point its name says").into());
    }
    Ok(Some(p))
}

/// Stores a finished point (replacing a stale one: a point's results depend only on the
/// sweep, which the file names).
pub(crate) fn save_point(dir: &Path, sweep: &Sweep, point: &PointResult) -> anyhow::Result<()> {
    let file = PointFile { plan_sha256: sweep.sha256.clone(), point: point.clone() };
    let bytes = serde_json::to_vec(&file)?;
    write_via_partial(&point_path(dir, point.index), |partial| Ok(std::fs::write(partial, &bytes)?))
}

/// `shard-K-of-N.json`.
pub(crate) fn shard_file_name(shard: Shard) -> String {
    format!("shard-{}-of-{}.json", shard.k, shard.n)
}

/// Writes a shard's points into `dir`; returns the file's path.
pub(crate) fn write_shard(
    dir: &Path,
    sweep: &Sweep,
    shard: Shard,
    points: &[PointResult],
) -> anyhow::Result<PathBuf> {
    let file = ShardFile {
        plan: sweep.json.clone(),
        plan_sha256: sweep.sha256.clone(),
        shard: ShardId { k: shard.k, n: shard.n },
        points: points.to_vec(),
    };
    let mut bytes = serde_json::to_vec_pretty(&file)?;
    bytes.push(b'\n');
    let path = dir.join(shard_file_name(shard));
    write_via_partial(&path, |partial| Ok(std::fs::write(partial, &bytes)?))?;
    Ok(path)
}

/// The shard files named by `args`: a file as is, a directory's `shard-K-of-N.json` files;
/// sorted, so a merge reads them in one order whatever the listing order.
pub(crate) fn shard_files(args: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for a in args {
        if a.is_file() {
            out.push(a.clone());
            continue;
        }
        let entries = std::fs::read_dir(a).map_err(|e| {
            InputError(format!(
                "{}: cannot read: {e}; give directories holding shard-K-of-N.json files",
                a.display()
            ))
        })?;
        let before = out.len();
        for e in entries {
            let path = e.map_err(|e| InputError(format!("{}: cannot read: {e}", a.display())))?.path();
            let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if name.starts_with("shard-") && name.ends_with(".json") && name.contains("-of-") {
                out.push(path);
            }
        }
        if out.len() == before {
            return Err(InputError(format!("{}: holds no shard-K-of-N.json file", a.display())).into());
        }
    }
    out.sort();
    out.dedup();
    Ok(out)
}

/// Reads one shard file.
pub(crate) fn read_shard(path: &Path) -> anyhow::Result<ShardFile> {
    let bytes =
        std::fs::read(path).map_err(|e| InputError(format!("{}: cannot read: {e}", path.display())))?;
    serde_json::from_slice(&bytes)
        .map_err(|e| InputError(format!("{}: not a sweep shard file ({e})", path.display())).into())
}
