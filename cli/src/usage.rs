//! The command line parsed as clap does, with one change to its usage errors: an unknown
//! argument's message shows the verb's whole usage line. clap's own, when it suggests a
//! similar flag, is written as if that flag were required (`compare --seeds 7` got
//! `Usage: formlog compare --seed <SEED> [RECORDING]`).

use crate::cli::Cli;
use clap::error::ErrorKind;
use clap::{CommandFactory, Parser};

/// The parsed command line; on a usage error, its message (exit 2), or help and version
/// as clap prints them.
pub(crate) fn parse() -> Cli {
    match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.kind() == ErrorKind::UnknownArgument => {
            let args: Vec<String> = std::env::args().skip(1).collect();
            eprint!("{}", with_whole_usage(&e.render().to_string(), &args));
            std::process::exit(crate::exit::Code::Error as i32)
        }
        Err(e) if e.kind() == ErrorKind::InvalidValue => invalid_value(e),
        Err(e) => e.exit(),
    }
}

/// Ends the process on a value outside an argument's allowed set (a strategy, a noise
/// model): the project's one line, `formlog: FLAG: invalid value `V`; allowed: …`, exit 2,
/// instead of clap's four.
fn invalid_value(e: clap::Error) -> ! {
    use clap::error::{ContextKind, ContextValue};
    let text = |kind| match e.get(kind) {
        Some(ContextValue::String(s)) => s.clone(),
        Some(ContextValue::Strings(v)) => v.join(", "),
        _ => String::new(),
    };
    // `--strategy <STRATEGY>` names the flag as the user typed it: its first word.
    let flag = text(ContextKind::InvalidArg);
    let flag = flag.split_whitespace().next().unwrap_or_default();
    let allowed = text(ContextKind::ValidValue);
    let allowed = if allowed.is_empty() { String::new() } else { format!("; allowed: {allowed}") };
    eprintln!("formlog: {flag}: invalid value `{}`{allowed}", text(ContextKind::InvalidValue));
    std::process::exit(crate::exit::Code::Error as i32)
}

/// `message` with its `Usage:` line replaced by the usage of the verb `args` name (the
/// subcommands they start with, as deep as they go).
fn with_whole_usage(message: &str, args: &[String]) -> String {
    let mut command = Cli::command();
    command.build();
    let mut verb = &command;
    for a in args {
        match verb.find_subcommand(a) {
            Some(sub) => verb = sub,
            None => break,
        }
    }
    let usage = verb.clone().render_usage().to_string();
    message
        .lines()
        .map(|l| if l.starts_with("Usage: ") { usage.trim_end() } else { l })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

#[cfg(test)]
mod tests {
    use super::with_whole_usage;

    #[test]
    fn the_usage_line_is_the_verbs_whole_one_not_clap_s_suggestion() {
        let clap_says = "error: unexpected argument '--seeds' found\n\n  tip: a similar argument exists: \
            '--seed'\n\n\
                         Usage: formlog compare --seed <SEED> [RECORDING]\n\nFor more information, try \
                         '--help'.\n";
        let args = ["compare", "--seeds", "7"].map(String::from);
        let fixed = with_whole_usage(clap_says, &args);
        assert_eq!(
            fixed,
            clap_says.replace("compare --seed <SEED> [RECORDING]", "compare [OPTIONS] [RECORDING]")
        );
        let nested = ["golden", "check", "--sed"].map(String::from);
        let fixed = with_whole_usage("error: x\n\nUsage: formlog golden check --seed\n", &nested);
        assert_eq!(fixed, "error: x\n\nUsage: formlog golden check [OPTIONS] <DIR>\n");
    }
}
