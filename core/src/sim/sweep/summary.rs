//! What a sweep keeps of each point: per strategy, the mean and spread of the run metrics
//! over the point's runs (Table 2's statistics), and each run's formation updates and
//! d_RMS, so two points can be compared run by run (their runs share seeds).

use crate::metrics::RunMetrics;
use crate::sim::study::Stats;
use serde::{Deserialize, Serialize};

/// Mean and sample standard deviation of one metric over a point's runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spread {
    /// Mean.
    pub avg: f64,
    /// Sample standard deviation (n − 1); 0 for a single run.
    pub std: f64,
}

impl Spread {
    fn of(values: impl Iterator<Item = f64>) -> Spread {
        let v: Vec<f64> = values.collect();
        let s = Stats::of(&v);
        Spread { avg: s.avg, std: s.std }
    }
}

/// One strategy at one point: the formation's metrics over the point's runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Strategy name.
    pub strategy: String,
    /// Runs behind the statistics.
    pub runs: u64,
    /// Formation update events (the paper's convention, docs/RULES.md §7).
    pub updates: Spread,
    /// Formation d_RMS (sum over robots), m.
    pub d_rms_m: Spread,
    /// Formation d_L2 (sum over robots), m·√s.
    pub d_l2_m: Spread,
    /// Wireless messages (requests + measurements + commands).
    pub wireless_messages: Spread,
    /// Of those, lost.
    pub lost_messages: Spread,
    /// Updates without a fresh measurement.
    pub unmeasured_updates: Spread,
    /// Commands that held a never-measured robot still, summed over robots.
    pub hold_updates: Spread,
    /// Each run's formation updates, in run order. Run k of every point and strategy starts
    /// from the same poses and noise, so these pair across points: differences between
    /// two points' runs are free of the run-to-run spread that `updates.std` carries.
    pub updates_by_run: Vec<u64>,
    /// Each run's formation d_RMS, m, in run order (paired as `updates_by_run`).
    pub d_rms_m_by_run: Vec<f64>,
}

impl Row {
    /// The statistics of `runs` (in run order) of `strategy`.
    pub fn of(strategy: &str, runs: &[RunMetrics]) -> Row {
        let s = |f: fn(&RunMetrics) -> f64| Spread::of(runs.iter().map(f));
        Row {
            strategy: strategy.to_string(),
            runs: runs.len() as u64,
            updates: s(|m| m.formation.updates as f64),
            d_rms_m: s(|m| m.formation.d_rms_m),
            d_l2_m: s(|m| m.formation.d_l2_m),
            wireless_messages: s(|m| m.wireless_messages as f64),
            lost_messages: s(|m| m.lost_messages as f64),
            unmeasured_updates: s(|m| m.unmeasured_updates as f64),
            hold_updates: s(|m| m.robots.iter().map(|r| r.hold_updates).sum::<u64>() as f64),
            updates_by_run: runs.iter().map(|m| m.formation.updates).collect(),
            d_rms_m_by_run: runs.iter().map(|m| m.formation.d_rms_m).collect(),
        }
    }
}

/// The results of one grid point: its values and a row per strategy, in the sweep's
/// strategy order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// Index in the grid.
    pub index: u64,
    /// The varied values, one per axis.
    pub values: Vec<f64>,
    /// One per strategy.
    pub rows: Vec<Row>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::{FormationMetrics, RobotMetrics};

    fn metrics(updates: u64, d_rms: f64, holds: [u64; 2]) -> RunMetrics {
        RunMetrics {
            robots: holds
                .iter()
                .enumerate()
                .map(|(i, &h)| RobotMetrics {
                    id: i as u32 + 1,
                    updates,
                    hold_updates: h,
                    d_rms_m: 0.0,
                    d_l2_m: 0.0,
                })
                .collect(),
            formation: FormationMetrics { updates, d_rms_m: d_rms, d_l2_m: 2.0 * d_rms },
            wireless_messages: 7 * updates,
            ..RunMetrics::default()
        }
    }

    #[test]
    fn a_row_is_the_mean_and_sample_std_of_its_runs() {
        let r = Row::of("centralized", &[metrics(40, 0.2, [1, 0]), metrics(60, 0.4, [2, 3])]);
        assert_eq!(r.runs, 2);
        // Mean of 40 and 60; sample std sqrt(((−10)² + 10²) / 1) = 10√2.
        assert_eq!(r.updates.avg, 50.0);
        assert!((r.updates.std - 10.0 * libm::sqrt(2.0)).abs() < 1e-12);
        assert!((r.d_rms_m.avg - 0.3).abs() < 1e-15);
        assert!((r.d_l2_m.avg - 0.6).abs() < 1e-15);
        assert_eq!(r.wireless_messages.avg, 350.0);
        // Holds summed over robots: 1 and 5.
        assert_eq!(r.hold_updates.avg, 3.0);
        // Each run's own values, in the order given.
        assert_eq!((r.updates_by_run, r.d_rms_m_by_run), (vec![40, 60], vec![0.2, 0.4]));
        let one = Row::of("periodic", &[metrics(6500, 0.3, [0, 0])]);
        assert_eq!((one.updates.avg, one.updates.std), (6500.0, 0.0));
    }
}
