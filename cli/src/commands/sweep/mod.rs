//! `formlog sweep`: scenario keys over a grid, every strategy at every point on the same
//! seeds, the Pareto front of updates against d_RMS (Remark 2); resumable per point,
//! split over machines with `--shard K/N` and joined with `sweep merge` (docs/SWEEP.md).

mod figure;
mod merge;
mod plan;
mod results;
mod store;

use crate::cli::{SweepArgs, SweepCommand, SweepRunArgs};
use crate::exit::{Code, InputError};
use crate::output::progress_bar;
use formlog_core::sim::{point_config, run_points, Axis, Grid, PointJobs, PointResult, Shard};
use plan::Sweep;
use std::path::Path;

/// Runs the verb.
pub(crate) fn run(a: SweepArgs) -> anyhow::Result<Code> {
    match a.merge {
        Some(SweepCommand::Merge(m)) => merge::run(m),
        None => compute(a.run),
    }
}

/// A `--max-d-rms` bound: a distance in metres.
fn bound(max_d_rms: Option<f64>) -> anyhow::Result<Option<f64>> {
    match max_d_rms {
        Some(b) if !(b.is_finite() && b >= 0.0) => {
            Err(InputError(format!("--max-d-rms: must be a distance in metres ≥ 0, got {b}")).into())
        }
        other => Ok(other),
    }
}

fn compute(a: SweepRunArgs) -> anyhow::Result<Code> {
    let out = a.out.clone().ok_or_else(|| InputError("--out DIR: required".into()))?;
    let max_d_rms = bound(a.max_d_rms)?;
    let shard = a.shard.as_deref().map(Shard::parse).transpose()?;
    if shard.is_some() && max_d_rms.is_some() {
        return Err(InputError(
            "--max-d-rms: a shard writes no results to summarize; give it to `formlog sweep merge`".into(),
        )
        .into());
    }
    let axes = a.vary.iter().map(|v| Axis::parse(v)).collect::<Result<Vec<_>, _>>()?;
    let base = plan::base(&a)?;
    let sweep = Sweep::new(&base, Grid::new(axes)?, plan::study(&a)?);
    plan::check(&sweep, &base, shard.unwrap_or(Shard::WHOLE))?;
    store::create_dir(&out)?;
    if shard.is_none() {
        results::refuse_other_sweep(&out, &sweep)?;
    }
    let owned: Vec<u64> = (0..sweep.grid.len()).filter(|&i| shard.unwrap_or(Shard::WHOLE).owns(i)).collect();
    let mut points = Vec::new();
    let mut missing = Vec::new();
    for &i in &owned {
        match store::load_point(&out, &sweep, i)? {
            Some(p) => points.push(p),
            None => missing.push(i),
        }
    }
    if let Some((file, s)) = &base.recording {
        crate::outln!(
            "counterfactual sweep on the world of {file} (recorded with {s}): every point \
            resimulated with paired noise"
        )?;
    }
    crate::outln!("{}", heading(&sweep, shard, owned.len(), missing.len(), &out))?;
    points.extend(compute_missing(&sweep, &base, &missing, &out)?);
    points.sort_by_key(|p| p.index);
    match shard {
        Some(sh) => {
            let path = store::write_shard(&out, &sweep, sh, &points)?;
            crate::outln!(
                "wrote {}; join the shards with `formlog sweep merge DIR... --out DIR`",
                path.display()
            )?;
        }
        None => {
            let paths = results::write(&out, &sweep, &points)?;
            let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
            crate::outln!("wrote {}", names.join(", "))?;
            crate::out!("{}", results::summary(&sweep, &points, max_d_rms))?;
        }
    }
    Ok(Code::Ok)
}

/// `sweep of paper-lab: 13 points × 3 strategies × 20 runs … (paired seeds); 13 to compute, 0 already in DIR/points`.
fn heading(sweep: &Sweep, shard: Option<Shard>, owned: usize, missing: usize, out: &Path) -> String {
    let runs = match sweep.study.runs {
        Some(n) => format!("{n} runs with initial positions within {} m", sweep.study.radius),
        None => "1 run from the scenario's poses".into(),
    };
    let share = match shard {
        Some(s) => format!(" · shard {}/{}: {owned} of the points", s.k, s.n),
        None => String::new(),
    };
    format!(
        "sweep of {}: {} points × {} strategies × {runs} (paired seeds){share}; {missing} to \
            compute, {} already in {}",
        sweep.scenario_name(),
        sweep.grid.len(),
        sweep.study.strategies.len(),
        owned - missing,
        out.join("points").display()
    )
}

/// Runs the missing points, storing each as it finishes; a progress bar counts runs.
fn compute_missing(
    sweep: &Sweep,
    base: &plan::Base,
    missing: &[u64],
    out: &Path,
) -> anyhow::Result<Vec<PointResult>> {
    let bar = progress_bar(missing.len() as u64 * sweep.study.runs_per_point(), "runs", false);
    let config = |i: u64| point_config(&base.config, &base.source, &sweep.grid.assignments(i));
    let keep = |p: &PointResult| store::save_point(out, sweep, p).map_err(Into::into);
    let jobs = PointJobs {
        grid: &sweep.grid,
        indices: missing,
        study: &sweep.study,
        config: &config,
        on_run: &|| bar.inc(1),
        keep: &keep,
    };
    let done = run_points(&jobs);
    bar.finish_and_clear();
    Ok(done?)
}
