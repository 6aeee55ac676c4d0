//! Sweeps (Remark 2 of the paper: the threshold V0, t_max, the gains or the loss rate trade
//! updates against tracking error): a grid of scenario overrides, every point run with
//! every strategy on the same seeds (paired, common random numbers), its statistics kept
//! per point so a sweep can resume and be split across machines.

pub mod spec;
pub mod summary;

pub use spec::{Axis, Grid, Shard};
pub use summary::{PointResult, Row};

use crate::config::{Config, ConfigError};
use crate::controller::trigger::Strategy;
use crate::sim::study;
use crate::sink::SinkError;
use rayon::prelude::*;

/// How each point is run: the strategies, and either one run from the scenario's poses
/// (`runs: None`, Table 1) or `runs` Monte Carlo runs with initial positions within
/// `radius` m of F_n (Table 2). Run `r` of every strategy and every point draws the same
/// poses and noise (the seed is the scenario's), so differences come from the point.
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    /// The strategies, in the order of the rows.
    pub strategies: Vec<Strategy>,
    /// Monte Carlo runs per point and strategy, or `None` for one run.
    pub runs: Option<u64>,
    /// Where Monte Carlo initial positions are drawn, m.
    pub radius: f64,
}

impl Study {
    /// Simulated runs per point (all strategies).
    pub fn runs_per_point(&self) -> u64 {
        self.runs.unwrap_or(1) * self.strategies.len() as u64
    }
}

/// Why a sweep stopped.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A point's configuration is not valid.
    #[error("sweep point {index}")]
    Config {
        /// The point.
        index: u64,
        /// Why.
        source: ConfigError,
    },
    /// A run of a point stopped (a non-finite value, [`crate::finite`]).
    #[error("sweep point {index}")]
    Run {
        /// The point.
        index: u64,
        /// Why.
        source: SinkError,
    },
    /// The caller could not keep a finished point.
    #[error("{0}")]
    Keep(KeepError),
}

/// The configuration of a grid point: `base` with the point's `KEY=VALUE` assignments
/// applied, validated. An assignment that does not apply is blamed on `--vary` (the user's
/// `--set` are already in `base`); anything else on `source`.
pub fn point_config(base: &Config, source: &str, assignments: &[String]) -> Result<Config, ConfigError> {
    let table = toml::Table::try_from(base).expect("a config is TOML");
    crate::config::from_table(source, table, assignments).map_err(|mut e| {
        if let Some(a) = e.source_name.strip_prefix("--set ") {
            e.source_name = format!("--vary point {a}");
        }
        e
    })
}

/// Runs one point's study of `cfg`; `on_run` is called after each run, from any thread.
pub fn run_point(cfg: &Config, study: &Study, on_run: &(dyn Fn() + Sync)) -> Result<Vec<Row>, SinkError> {
    let per_strategy: Vec<(Strategy, Vec<_>)> = match study.runs {
        None => study::compare(cfg, &study.strategies)?.into_iter().map(|(s, m)| (s, vec![m])).collect(),
        Some(runs) => study::monte_carlo(cfg, &study.strategies, runs, study.radius, on_run)?,
    };
    if study.runs.is_none() {
        per_strategy.iter().for_each(|_| on_run());
    }
    Ok(per_strategy.iter().map(|(s, m)| Row::of(s.name(), m)).collect())
}

/// Why the caller could not keep a finished point (its own error, boxed).
pub type KeepError = Box<dyn std::error::Error + Send + Sync>;

/// What [`run_points`] needs from its caller.
pub struct PointJobs<'a> {
    /// The grid.
    pub grid: &'a Grid,
    /// Indices of the points to compute.
    pub indices: &'a [u64],
    /// How each point is run.
    pub study: &'a Study,
    /// The configuration of a point, from its index.
    pub config: &'a (dyn Fn(u64) -> Result<Config, ConfigError> + Sync),
    /// Called after each run, from any thread (a progress bar).
    pub on_run: &'a (dyn Fn() + Sync),
    /// Called with each finished point as soon as it is done, from any thread (to store
    /// it, so an interrupted sweep resumes from there).
    pub keep: &'a (dyn Fn(&PointResult) -> Result<(), KeepError> + Sync),
}

/// Computes the points of `jobs.indices` in parallel (across points, and across runs
/// inside each) and returns them in the order of the indices. Each point's result
/// depends only on its configuration, never on the schedule (docs/RULES.md §3).
pub fn run_points(jobs: &PointJobs<'_>) -> Result<Vec<PointResult>, SweepError> {
    jobs.indices
        .par_iter()
        .with_max_len(1)
        .map(|&index| {
            let cfg = (jobs.config)(index).map_err(|source| SweepError::Config { index, source })?;
            let rows = run_point(&cfg, jobs.study, jobs.on_run)
                .map_err(|source| SweepError::Run { index, source })?;
            let point = PointResult { index, values: jobs.grid.values(index), rows };
            (jobs.keep)(&point).map_err(SweepError::Keep)?;
            Ok(point)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;
    use std::sync::atomic::{AtomicU64, Ordering};

    fn short(overrides: &[String]) -> Config {
        let mut o = vec!["run.duration=3".to_string()];
        o.extend_from_slice(overrides);
        config::load("paper-sim", &o).unwrap()
    }

    #[test]
    fn a_point_config_is_the_base_with_its_values_and_blames_vary() {
        let base = short(&["controller.kv=0.5".into()]);
        let c = point_config(&base, "paper-sim", &["controller.v0=3e-4".into(), "controller.t_max=2".into()])
            .unwrap();
        assert_eq!((c.controller.v0, c.controller.t_max, c.controller.kv), (3e-4, 2.0, 0.5));
        let mut want = base.clone();
        want.controller.v0 = 3e-4;
        want.controller.t_max = 2.0;
        assert_eq!(c, want);
        let e = point_config(&base, "paper-sim", &["controller.v0=-1".into()]).unwrap_err().to_string();
        assert!(e.starts_with("--vary point controller.v0=-1: must be > 0"), "{e}");
        let e = point_config(&base, "paper-sim", &["controller.vzero=1".into()]).unwrap_err().to_string();
        assert!(e.starts_with("--vary point controller.vzero=1: unknown key `vzero`"), "{e}");
    }

    #[test]
    fn a_point_pairs_its_strategies_on_the_scenario_runs() {
        let study =
            Study { strategies: vec![Strategy::Centralized, Strategy::Periodic], runs: Some(2), radius: 1.0 };
        let runs = AtomicU64::new(0);
        let rows = run_point(&short(&[]), &study, &|| {
            runs.fetch_add(1, Ordering::SeqCst);
        })
        .unwrap();
        assert_eq!(runs.load(Ordering::SeqCst), 4);
        assert_eq!(rows.iter().map(|r| r.strategy.as_str()).collect::<Vec<_>>(), ["centralized", "periodic"]);
        // The same two Monte Carlo runs as compare --runs 2 (same poses, same noise).
        let mc = study::monte_carlo(&short(&[]), &study.strategies, 2, 1.0, &|| {}).unwrap();
        assert_eq!(rows[1], Row::of("periodic", &mc[1].1));
        // Periodic updates every Δ: 3 s / 10 ms = 300 updates in every run.
        assert_eq!((rows[1].updates.avg, rows[1].updates.std), (300.0, 0.0));
    }

    #[test]
    fn points_come_back_in_index_order_whatever_the_schedule() {
        let grid = Grid::new(vec![Axis::parse("controller.v0=1e-5,1e-4,1e-3,1e-2").unwrap()]).unwrap();
        let study = Study { strategies: vec![Strategy::Centralized], runs: None, radius: 0.0 };
        let config = |i: u64| {
            config::load("paper-sim", &[&["run.duration=3".to_string()], &grid.assignments(i)[..]].concat())
        };
        let kept = std::sync::Mutex::new(Vec::new());
        let keep = |p: &PointResult| {
            kept.lock().unwrap().push(p.index);
            Ok(())
        };
        let jobs = PointJobs {
            grid: &grid,
            indices: &[3, 0, 2],
            study: &study,
            config: &config,
            on_run: &|| {},
            keep: &keep,
        };
        let points = run_points(&jobs).unwrap();
        assert_eq!(points.iter().map(|p| p.index).collect::<Vec<_>>(), [3, 0, 2]);
        let mut k = kept.into_inner().unwrap();
        k.sort();
        assert_eq!(k, [0, 2, 3]);
        // Each point equals its run alone.
        for p in &points {
            let alone = run_point(&config(p.index).unwrap(), &study, &|| {}).unwrap();
            assert_eq!(p.rows, alone);
            assert_eq!(p.values, grid.values(p.index));
        }
    }
}
