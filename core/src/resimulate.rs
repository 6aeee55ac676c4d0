//! Counterfactuals: the configuration a recording is resimulated on (`replay --strategy`,
//! `compare FIELD`, `sweep FIELD`). Above both the recordings and the calibration it uses:
//! a simulated recording's own scenario, or a field recording's world calibrated from it.

use crate::calibrate::{calibrate_source, CalibrationError, Verdict};
use crate::config::{from_table, Config, ConfigError};
use crate::recording::{LogError, RecordRunError, Source, WorldKind};
use crate::sim::NoiseModel;
use std::path::Path;

/// A counterfactual: why it could not run.
#[derive(Debug, thiserror::Error)]
pub enum ResimulationError {
    /// The recording cannot be used.
    #[error(transparent)]
    Log(#[from] LogError),
    /// An override does not apply.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A field recording's world could not be calibrated.
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    /// The new recording could not be made.
    #[error(transparent)]
    Record(#[from] RecordRunError),
    /// `--noise empirical` of a simulated recording.
    #[error(
        "{0}: --noise empirical resamples what a field recording showed; a simulated recording's \
        world is its scenario (use --noise parametric)"
    )]
    NothingToResample(String),
}

/// What a counterfactual of a field recording knows of the world it was calibrated to.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibrated {
    /// The calibration's one line, for the derived recording's provenance.
    pub summary: String,
    /// Whether its predictions may be believed, and why not: shown beside every one.
    pub verdict: Verdict,
}

/// The configuration of a counterfactual: the recorded one with `overrides` applied; for
/// a field recording, the recorded one with the world calibrated from it, its noise and
/// delays drawn as `noise` says (with the calibration's one-line summary, for the
/// provenance, and its verdict, which every prediction from it carries).
pub fn counterfactual_config(
    path: &Path,
    src: &Source,
    overrides: &[String],
    noise: NoiseModel,
) -> Result<(Config, Option<Calibrated>), ResimulationError> {
    let (base, calibration, empirical) = match src.run.world {
        WorldKind::Simulation if noise == NoiseModel::Empirical => {
            return Err(ResimulationError::NothingToResample(path.display().to_string()))
        }
        WorldKind::Simulation => (src.config.clone(), None, None),
        _ => {
            let c = calibrate_source(src)?;
            let empirical = (noise == NoiseModel::Empirical).then(|| std::sync::Arc::new(c.samples.clone()));
            let summary = match &empirical {
                Some(e) => format!("{}; {}", c.summary(), e.summary()),
                None => c.summary(),
            };
            (c.config.clone(), Some(Calibrated { summary, verdict: c.fit_check.verdict() }), empirical)
        }
    };
    let table: toml::Table = toml::Table::try_from(&base).expect("config is TOML");
    let source_name = format!("{} (recorded scenario)", path.display());
    let mut cfg = from_table(&source_name, table, overrides)?;
    cfg.world.empirical = empirical;
    Ok((cfg, calibration))
}
