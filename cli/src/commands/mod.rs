//! One file per verb; [`dispatch`] runs the verb and returns its exit code.

mod calibrate;
mod capture;
mod cat;
mod compare;
mod diff;
mod emulate;
pub(crate) mod explain;
mod export;
mod golden;
mod import;
mod info;
mod play;
mod plot;
mod record;
mod recover;
mod replay;
mod report;
mod scenario;
mod study;
mod sweep;
mod verdict;

use crate::cli::{Cli, Command, ScenarioArgs};
use crate::exit::{Code, InputError};
use formlog_core::Config;
use formlog_core::Strategy;

/// Runs the command.
pub(crate) fn dispatch(cli: Cli) -> anyhow::Result<Code> {
    match cli.command {
        Command::Compare(a) => compare::run(a),
        Command::Record(a) => record::run(a),
        Command::Info(a) => info::run(a),
        Command::Cat(a) => cat::run(a),
        Command::Recover(a) => recover::run(a),
        Command::Replay(a) => replay::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Diff(a) => diff::run(a),
        Command::Explain(a) => explain::run(a),
        Command::Report(a) => report::run(a),
        Command::Scenario(c) => scenario::run(c),
        Command::Capture(a) => capture::run(a),
        Command::Golden(c) => golden::run(c),
        Command::Sweep(a) => sweep::run(a),
        Command::Emulate(a) => emulate::run(a),
        Command::Play(a) => play::run(a),
        Command::Export(a) => export::run(a),
        Command::Import(a) => import::run(a),
        Command::Calibrate(a) => calibrate::run(a),
    }
}

/// Loads the scenario with its overrides and seed.
pub(crate) fn load_scenario(a: &ScenarioArgs) -> anyhow::Result<Config> {
    load_scenario_or(a, formlog_core::config::DEFAULT_SCENARIO)
}

/// The built-in scenario `capture` and `emulate` run without --scenario: the one with a
/// `[field]` section (every device on loopback).
pub(crate) const DEFAULT_FIELD_SCENARIO: &str = "field-loopback";

/// Loads the scenario with its overrides and seed, `default` when none is given.
pub(crate) fn load_scenario_or(a: &ScenarioArgs, default: &str) -> anyhow::Result<Config> {
    let mut overrides = a.overrides.clone();
    if let Some(seed) = a.seed {
        overrides.push(format!("run.seed={seed}"));
    }
    let name = a.scenario.as_deref().unwrap_or(default);
    Ok(formlog_core::config::load(name, &overrides)?)
}

/// Parses strategy names, rejecting unknown ones and duplicates.
pub(crate) fn parse_strategies(names: &[String]) -> anyhow::Result<Vec<Strategy>> {
    let mut out = Vec::new();
    for n in names {
        let s: Strategy = n.trim().parse()?;
        if out.contains(&s) {
            return Err(InputError(format!("--strategies: `{n}` is listed twice")).into());
        }
        out.push(s);
    }
    if out.is_empty() {
        return Err(InputError(
            "--strategies: give at least one of periodic, centralized, decentralized".into(),
        )
        .into());
    }
    Ok(out)
}

/// A verb that takes its world from a recording refuses a scenario or seed of its own
/// (other `--set` keys still apply).
pub(crate) fn refuse_own_world(file: &std::path::Path, a: &ScenarioArgs) -> anyhow::Result<()> {
    let reseeded = a.overrides.iter().any(|o| o.trim_start().starts_with("run.seed"));
    if a.scenario.is_some() || a.seed.is_some() || reseeded {
        return Err(InputError(format!(
            "{}: a recording brings its own scenario and seed; drop --scenario, --seed and \
                --set run.seed (other --set keys still apply)",
            file.display()
        ))
        .into());
    }
    Ok(())
}

/// Where Monte Carlo initial positions are drawn around F_n by default, m (Table 2).
pub(crate) const DEFAULT_RADIUS_M: f64 = 2.0;

/// A study's `--radius` (the default when not given), checked against the coordinate limit.
pub(crate) fn study_radius(given: Option<f64>) -> Result<f64, crate::exit::InputError> {
    use formlog_core::config::limits::MAX_COORD_M;
    let radius = given.unwrap_or(DEFAULT_RADIUS_M);
    if radius.is_finite() && (0.0..=MAX_COORD_M).contains(&radius) {
        return Ok(radius);
    }
    Err(crate::exit::InputError(format!(
        "--radius: must be a distance in metres in [0, {MAX_COORD_M}], got {radius}"
    )))
}
