//! A world resampled from a field recording (`--noise empirical`): instead of the fitted
//! distributions, each camera error and delay is one the recording showed, picked by the
//! same counter-based draw the parametric world uses (so runs stay paired and seeded).

use serde::{Deserialize, Serialize};

/// How a resimulation of a field recording draws its camera errors and delays.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NoiseModel {
    /// From the fitted distributions: Gaussian camera noise, uniform delays.
    #[default]
    Parametric,
    /// Resampled from what the recording showed (its delays and the residuals of its
    /// poses about their local fits).
    Empirical,
}

impl NoiseModel {
    /// The name the command line and the provenance use.
    pub fn name(self) -> &'static str {
        match self {
            NoiseModel::Parametric => "parametric",
            NoiseModel::Empirical => "empirical",
        }
    }
}

/// What a field recording showed of its world, sample by sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Empirical {
    /// Each measurement's acquisition to sending, ns.
    pub sensor_delay_ns: Vec<u64>,
    /// Each measurement's sending to the Centre's read, ns.
    pub network_delay_ns: Vec<u64>,
    /// Camera errors (x m, y m, θ rad): residuals of the poses about their local fits,
    /// scaled to the noise's variance. Empty when the recording's measurements are too
    /// sparse to show them (self-triggered runs): the fitted Gaussian is drawn instead.
    pub pose_noise: Vec<[f64; 3]>,
}

impl Empirical {
    /// The sample `u` ∈ [0, 1) picks, each with probability 1/n; `None` when there is none.
    pub fn pick<T: Copy>(samples: &[T], u: f64) -> Option<T> {
        let n = samples.len();
        (n > 0).then(|| samples[((u * n as f64) as usize).min(n - 1)])
    }

    /// One line for the provenance: what is resampled.
    pub fn summary(&self) -> String {
        let pose = if self.pose_noise.is_empty() {
            "the fitted Gaussian camera noise (too few close measurements to resample)".to_string()
        } else {
            format!("{} camera errors", self.pose_noise.len())
        };
        format!(
            "noise: empirical, resampling {} sensor delays, {} network delays and {pose}",
            self.sensor_delay_ns.len(),
            self.network_delay_ns.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sample_is_picked_by_an_equal_share_of_the_unit_interval() {
        let s = [10u64, 20, 30, 40];
        assert_eq!(Empirical::pick(&s, 0.0), Some(10));
        assert_eq!(Empirical::pick(&s, 0.2499), Some(10));
        assert_eq!(Empirical::pick(&s, 0.25), Some(20));
        assert_eq!(Empirical::pick(&s, 0.999_999), Some(40));
        assert_eq!(Empirical::pick::<u64>(&[], 0.5), None);
    }
}
