//! Comparisons and the statistical study (Table 1 and Table 2 of the paper): independent
//! runs in parallel over the cores (parallelism only across runs, docs/RULES.md §3).

use crate::config::Config;
use crate::controller::trigger::Strategy;
use crate::metrics::plotdata::PlotData;
use crate::metrics::RunMetrics;
use crate::sim::noise::{DrawKey, Noise, Stream};
use crate::sim::run;
use crate::sink::{NullSink, SinkError};
use rayon::prelude::*;
use serde::Serialize;

/// Runs every strategy once on the same config and seed (paired noise). Fails only when
/// a run's numbers stop being finite ([`crate::finite`]).
pub fn compare(cfg: &Config, strategies: &[Strategy]) -> Result<Vec<(Strategy, RunMetrics)>, SinkError> {
    strategies.par_iter().map(|&s| Ok((s, run(cfg, s, &mut NullSink)?.metrics))).collect()
}

/// The figure series of every strategy, one per run.
type PlotRuns = (Vec<(Strategy, RunMetrics)>, Vec<PlotData>);

/// Like [`compare`], also gathering each run's figure series.
pub fn compare_with_plot_data(cfg: &Config, strategies: &[Strategy]) -> Result<PlotRuns, SinkError> {
    let runs: Vec<((Strategy, RunMetrics), PlotData)> = strategies
        .par_iter()
        .map(|&s| {
            let mut data = PlotData::new(s.name(), cfg.controller.kv, cfg.robots.len());
            let m = run(cfg, s, &mut data)?.metrics;
            Ok(((s, m), data))
        })
        .collect::<Result<_, SinkError>>()?;
    Ok(runs.into_iter().unzip())
}

/// How many draws a run may take to find initial poses every camera sees.
const MAX_POSE_DRAWS: u64 = 1000;

/// The config of Monte Carlo run `index`: each robot's initial position drawn uniformly
/// in the disc of `radius` metres around its configured F_n, and its heading uniformly in
/// (−π, π]. A position no camera sees is drawn again. Draws are counter-based on
/// (seed, run, robot), so run `index` is the same whatever the number of runs or threads.
pub fn monte_carlo_config(cfg: &Config, index: u64, radius: f64) -> Config {
    let noise = Noise::new(cfg.run.seed);
    let mut out = cfg.clone();
    for (i, robot) in out.robots.iter_mut().enumerate() {
        let nominal = cfg.robots[i].initial;
        for attempt in 0..MAX_POSE_DRAWS {
            let key = DrawKey {
                stream: Stream::InitialPose,
                robot: formlog_schemas::RobotId::from_index(i).get(),
                channel: 0,
                instant: index * MAX_POSE_DRAWS + attempt,
            };
            let [u_r, u_phi, u_theta] = noise.uniforms::<3>(key);
            let r = radius * libm::sqrt(u_r);
            let phi = 2.0 * std::f64::consts::PI * u_phi;
            let x = nominal[0] + r * libm::cos(phi);
            let y = nominal[1] + r * libm::sin(phi);
            if cfg.cameras.iter().any(|c| c.sees(x, y)) {
                robot.initial =
                    [x, y, crate::controller::angle::wrap(std::f64::consts::PI * (2.0 * u_theta - 1.0))];
                break;
            }
        }
    }
    out
}

/// The config of seed-study run `index`: the same initial poses, the seed moved on by
/// `index` (run 0 is the configured seed itself), so the runs differ in their noise,
/// delays and losses only: what a prediction for one captured experiment varies.
pub fn seeded_config(cfg: &Config, index: u64) -> Config {
    let mut out = cfg.clone();
    out.run.seed = cfg.run.seed.wrapping_add(index);
    out
}

/// Runs `runs` Monte Carlo runs of every strategy, in parallel. `on_done` is called after
/// each (run, strategy) pair, from any thread. Results are ordered by strategy, then run.
pub fn monte_carlo(
    cfg: &Config,
    strategies: &[Strategy],
    runs: u64,
    radius: f64,
    on_done: &(dyn Fn() + Sync),
) -> Result<Vec<(Strategy, Vec<RunMetrics>)>, SinkError> {
    study_of(strategies, runs, &|r| monte_carlo_config(cfg, r, radius), on_done)
}

/// [`monte_carlo`] over seeds instead of poses: run `r` is [`seeded_config`]`(cfg, r)`.
pub fn seed_study(
    cfg: &Config,
    strategies: &[Strategy],
    runs: u64,
    on_done: &(dyn Fn() + Sync),
) -> Result<Vec<(Strategy, Vec<RunMetrics>)>, SinkError> {
    study_of(strategies, runs, &|r| seeded_config(cfg, r), on_done)
}

/// Every strategy over the runs `config_of(0..runs)`, in parallel.
fn study_of(
    strategies: &[Strategy],
    runs: u64,
    config_of: &(dyn Fn(u64) -> Config + Sync),
    on_done: &(dyn Fn() + Sync),
) -> Result<Vec<(Strategy, Vec<RunMetrics>)>, SinkError> {
    let jobs: Vec<(usize, u64)> =
        (0..strategies.len()).flat_map(|s| (0..runs).map(move |r| (s, r))).collect();
    // One task per run, so an idle thread steals single runs (periodic ones are ~8× longer).
    let results: Vec<RunMetrics> = jobs
        .par_iter()
        .with_max_len(1)
        .map(|&(s, r)| {
            let m = run(&config_of(r), strategies[s], &mut NullSink)?.metrics;
            on_done();
            Ok(m)
        })
        .collect::<Result<_, SinkError>>()?;
    let mut it = results.into_iter();
    Ok(strategies.iter().map(|&s| (s, it.by_ref().take(runs as usize).collect())).collect())
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    /// Mean.
    pub avg: f64,
    /// Sample standard deviation (n − 1); 0 for a single value.
    pub std: f64,
}

impl Stats {
    /// Statistics of a list of values.
    pub fn of(values: &[f64]) -> Stats {
        let n = values.len() as f64;
        if values.is_empty() {
            return Stats { avg: 0.0, std: 0.0 };
        }
        let avg = values.iter().sum::<f64>() / n;
        let var = if values.len() < 2 {
            0.0
        } else {
            values.iter().map(|v| (v - avg) * (v - avg)).sum::<f64>() / (n - 1.0)
        };
        Stats { avg, std: libm::sqrt(var) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;

    #[test]
    fn stats_by_hand() {
        let s = Stats::of(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(s.avg, 5.0);
        assert!((s.std - libm::sqrt(32.0 / 7.0)).abs() < 1e-12);
    }

    #[test]
    fn monte_carlo_poses_are_within_radius_and_seen() {
        let c = config::load("paper-lab", &[]).unwrap();
        for k in 0..200 {
            let m = monte_carlo_config(&c, k, 2.0);
            for (a, b) in m.robots.iter().zip(&c.robots) {
                let d = libm::hypot(a.initial[0] - b.initial[0], a.initial[1] - b.initial[1]);
                assert!(d <= 2.0 + 1e-12);
                assert!(c.cameras.iter().any(|cam| cam.sees(a.initial[0], a.initial[1])));
                assert!(a.initial[2] > -std::f64::consts::PI && a.initial[2] <= std::f64::consts::PI);
            }
            assert!(m.validate().is_ok());
        }
        assert_eq!(monte_carlo_config(&c, 5, 2.0), monte_carlo_config(&c, 5, 2.0));
        assert_ne!(monte_carlo_config(&c, 5, 2.0), monte_carlo_config(&c, 6, 2.0));
    }
}
