//! `formlog scenario show|list`.

use crate::cli::ScenarioCommand;
use crate::exit::{Code, InputError};
use crate::{out, outln};
use formlog_core::config::BUILTIN_SCENARIOS;

/// Runs the verb.
pub(crate) fn run(c: ScenarioCommand) -> anyhow::Result<Code> {
    match c {
        ScenarioCommand::Show { name } => {
            let Some((_, text)) = BUILTIN_SCENARIOS.iter().find(|(n, _)| *n == name) else {
                let names: Vec<&str> = BUILTIN_SCENARIOS.iter().map(|(n, _)| *n).collect();
                return Err(InputError(format!(
                    "{name}: unknown scenario; built-in scenarios are {}",
                    names.join(", ")
                ))
                .into());
            };
            out!("{text}")?;
        }
        ScenarioCommand::List => {
            for (name, _) in BUILTIN_SCENARIOS {
                outln!("{name}")?;
            }
        }
    }
    Ok(Code::Ok)
}
