//! What a sweep is — its base scenario (or recording), grid, strategies and runs — as the
//! JSON every result file carries, and the SHA-256 of that JSON that ties point files,
//! shards and results to one sweep.

use super::super::{load_scenario, parse_strategies};
use crate::cli::SweepRunArgs;
use crate::exit::InputError;
use formlog_core::config::limits::{MAX_SWEEP_ROBOT_TICKS, MAX_SWEEP_RUNS};
use formlog_core::recording;
use formlog_core::recording::WorldKind;
use formlog_core::sim::{point_config, Axis, Grid, NoiseModel, Shard, Study};
use formlog_core::{Config, Strategy};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

/// Version of the sweep files' layout (point files, shards, results). 2: each row keeps
/// its runs' formation updates and d_RMS (for the paired intervals of `pareto.svg`).
const SWEEP_FORMAT: u64 = 2;

/// A sweep: its grid and study, the JSON that describes it and that JSON's SHA-256.
pub(crate) struct Sweep {
    /// The description every result file carries.
    pub(crate) json: Value,
    /// SHA-256 (hex) of `json` as serialized.
    pub(crate) sha256: String,
    /// The points.
    pub(crate) grid: Grid,
    /// How each point runs.
    pub(crate) study: Study,
}

/// Where the points start from: a scenario, or a simulated recording's world.
pub(crate) struct Base {
    /// The base configuration (scenario, `--set`, `--seed`; or the recording's world).
    pub(crate) config: Config,
    /// What a configuration error is blamed on.
    pub(crate) source: String,
    /// For a counterfactual sweep: the recording and its strategy.
    pub(crate) recording: Option<(String, Strategy)>,
}

impl Sweep {
    /// The sweep of `grid` and `study` from `base`.
    pub(crate) fn new(base: &Base, grid: Grid, study: Study) -> Sweep {
        let vary: Vec<Value> =
            grid.axes().iter().map(|a| json!({"key": a.key, "values": a.values})).collect();
        let json = json!({
            "sweep_format": SWEEP_FORMAT,
            "formlog_version": env!("CARGO_PKG_VERSION"),
            "scenario": serde_json::to_value(&base.config).expect("a config serializes"),
            "recorded_strategy": base.recording.as_ref().map(|(_, s)| s.name()),
            "vary": vary,
            "strategies": study.strategies.iter().map(|s| s.name()).collect::<Vec<_>>(),
            "runs": study.runs,
            "radius_m": study.runs.map(|_| study.radius),
        });
        Sweep { sha256: sha256(&json), json, grid, study }
    }

    /// The sweep a shard or results file describes (`file` names it in errors).
    pub(crate) fn from_json(json: &Value, file: &str) -> anyhow::Result<Sweep> {
        let bad = |what: &str| InputError(format!("{file}: not a formlog sweep file ({what})"));
        if json["sweep_format"].as_u64() != Some(SWEEP_FORMAT) {
            return Err(bad(&format!("sweep_format must be {SWEEP_FORMAT}")).into());
        }
        let axes = json["vary"]
            .as_array()
            .ok_or_else(|| bad("no vary"))?
            .iter()
            .map(|a| {
                let key = a["key"].as_str().ok_or_else(|| bad("a vary key"))?.to_string();
                let values = serde_json::from_value(a["values"].clone()).map_err(|_| bad("vary values"))?;
                Ok(Axis { key, values })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let names: Vec<String> =
            serde_json::from_value(json["strategies"].clone()).map_err(|_| bad("strategies"))?;
        let study = Study {
            strategies: parse_strategies(&names)?,
            runs: json["runs"].as_u64(),
            radius: json["radius_m"].as_f64().unwrap_or(0.0),
        };
        Ok(Sweep { sha256: sha256(json), json: json.clone(), grid: Grid::new(axes)?, study })
    }

    /// The varied keys, in order.
    pub(crate) fn keys(&self) -> Vec<&str> {
        self.grid.axes().iter().map(|a| a.key.as_str()).collect()
    }

    /// The scenario's name, for headings.
    pub(crate) fn scenario_name(&self) -> &str {
        self.json["scenario"]["name"].as_str().unwrap_or("?")
    }
}

/// SHA-256 (hex) of a JSON value as serialized.
fn sha256(json: &Value) -> String {
    let bytes = serde_json::to_vec(json).expect("JSON serializes");
    Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// The base of the sweep: the scenario, or the world of a simulated recording (a field
/// recording is refused: no calibrated resimulation exists yet).
pub(crate) fn base(a: &SweepRunArgs) -> anyhow::Result<Base> {
    let Some(file) = &a.recording else {
        let config = load_scenario(&a.scenario)?;
        let source = a.scenario.scenario.clone().unwrap_or_else(|| config.name.clone());
        return Ok(Base { config, source, recording: None });
    };
    crate::commands::refuse_own_world(file, &a.scenario)?;
    let src = recording::source(file)?;
    if src.run.world != WorldKind::Simulation {
        return Err(InputError(format!(
            "{}: a field recording; a sweep resimulates a world, and calibrated resimulation \
                of field recordings does not exist yet (only a simulated recording can be swept)",
            file.display()
        ))
        .into());
    }
    let (config, _) = formlog_core::resimulate::counterfactual_config(
        file,
        &src,
        &a.scenario.overrides,
        NoiseModel::Parametric,
    )?;
    let source = format!("{} (recorded scenario)", file.display());
    Ok(Base { config, source, recording: Some((file.display().to_string(), src.strategy)) })
}

/// The strategies and runs of every point, within the documented limits.
pub(crate) fn study(a: &SweepRunArgs) -> anyhow::Result<Study> {
    Ok(crate::commands::study::plan(&a.study)?)
}

/// Checks, before any run, that every point's configuration is valid and that the sweep
/// is within the sweep limits: the whole grid's runs, and this shard's robot-instants.
pub(crate) fn check(sweep: &Sweep, base: &Base, shard: Shard) -> anyhow::Result<()> {
    let (points, per_point) = (sweep.grid.len(), sweep.study.runs_per_point());
    // Both factors are bounded (points ≤ 10⁵, runs ≤ 10⁵ × 3): no overflow.
    let runs = points * per_point;
    if runs > MAX_SWEEP_RUNS {
        return Err(InputError(format!(
            "sweep size: {points} points × {} strategies × {} runs = {runs} runs; at most \
                {MAX_SWEEP_RUNS} (the sweep runs limit); use fewer points or runs",
            sweep.study.strategies.len(),
            sweep.study.runs.unwrap_or(1)
        ))
        .into());
    }
    let mut work: u64 = 0;
    for index in 0..points {
        let cfg = point_config(&base.config, &base.source, &sweep.grid.assignments(index))?;
        if shard.owns(index) {
            work = work.saturating_add(cfg.robot_ticks() * per_point);
        }
    }
    if work > MAX_SWEEP_ROBOT_TICKS {
        return Err(InputError(format!(
            "sweep size: this process would simulate {work} robot-instants; at most \
                {MAX_SWEEP_ROBOT_TICKS} (the sweep work limit); split the grid with --shard K/N \
                or use fewer runs"
        ))
        .into());
    }
    Ok(())
}
