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

    /// One line for the provenance: what is resampled, and what is drawn from the fit
    /// because the recording holds no samples of it.
    pub fn summary(&self) -> String {
        let parts = [
            (self.sensor_delay_ns.len(), "sensor delays"),
            (self.network_delay_ns.len(), "network delays"),
            (self.pose_noise.len(), "camera errors"),
        ];
        let resampled: Vec<String> =
            parts.iter().filter(|(n, _)| *n > 0).map(|(n, what)| format!("{n} {what}")).collect();
        let fitted: Vec<&str> = parts.iter().filter(|(n, _)| *n == 0).map(|(_, what)| *what).collect();
        let mut line = match resampled.split_last() {
            None => "noise: empirical, but nothing to resample".to_string(),
            Some((last, [])) => format!("noise: empirical, resampling {last}"),
            Some((last, rest)) => format!("noise: empirical, resampling {} and {last}", rest.join(", ")),
        };
        if !fitted.is_empty() {
            line += &format!(
                "; from the fit: the {} (the recording holds none to resample)",
                fitted.join(" and ")
            );
        }
        line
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

    #[test]
    fn the_summary_names_what_is_resampled_and_what_is_drawn_from_the_fit() {
        let full = Empirical {
            sensor_delay_ns: vec![1; 3],
            network_delay_ns: vec![2; 3],
            pose_noise: vec![[0.0; 3]; 9],
        };
        assert_eq!(
            full.summary(),
            "noise: empirical, resampling 3 sensor delays, 3 network delays and 9 camera errors"
        );
        let bag = Empirical { pose_noise: vec![[0.0; 3]; 9], ..Empirical::default() };
        assert_eq!(
            bag.summary(),
            "noise: empirical, resampling 9 camera errors; from the fit: the sensor delays \
                and network delays (the recording holds none to resample)"
        );
    }
}
