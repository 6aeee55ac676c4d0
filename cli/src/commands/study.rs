//! The study flags of `compare` and `sweep run` (`--strategies`, `--runs`, `--radius`),
//! checked once into the [`Study`] both run.

use crate::cli::StudyArgs;
use crate::exit::InputError;
use formlog_core::config::limits::MAX_RUNS;
use formlog_core::sim::Study;
use formlog_core::Strategy;

/// The study the flags ask for, or one line naming the flag that does not fit: strategies
/// listed once each, `--runs` within the study runs limit, `--radius` only with `--runs`.
pub(crate) fn plan(a: &StudyArgs) -> Result<Study, InputError> {
    let mut strategies: Vec<Strategy> = Vec::new();
    for s in a.strategies.iter().map(|&s| Strategy::from(s)) {
        if strategies.contains(&s) {
            return Err(InputError(format!("--strategies: `{s}` is listed twice")));
        }
        strategies.push(s);
    }
    if a.radius.is_some() && a.runs.is_none() {
        return Err(InputError(
            "--radius: only applies with --runs N (without it each run starts from the scenario's poses)"
                .into(),
        ));
    }
    if let Some(runs) = a.runs.filter(|r| !(1..=MAX_RUNS).contains(r)) {
        return Err(InputError(format!("--runs {runs}: must be in 1..={MAX_RUNS} (the study runs limit)")));
    }
    let radius = super::study_radius(a.radius)?;
    Ok(Study { strategies, runs: a.runs, radius })
}
