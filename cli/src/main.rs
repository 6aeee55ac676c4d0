//! `formlog`: record, replay and compare self-triggered formation-control experiments.
//!
//! This file only maps an outcome to an exit code (README.md's table, [`exit::Code`]):
//! 0 success / identical, 1 differences found (nothing else), 2 any error,
//! 3 finished with data loss, 130 interrupted (Ctrl-C, SIGTERM, SIGHUP).

mod cli;
mod commands;
mod exit;
mod files;
mod interrupt;
mod live_view;
mod output;
mod pace;
mod plot;
#[cfg(feature = "ros2-live")]
mod ros2_live;
mod usage;

use std::process::ExitCode;

fn main() -> ExitCode {
    let args = usage::parse();
    interrupt::install();
    match commands::dispatch(args) {
        Ok(code) => ExitCode::from(code as u8),
        // `formlog cat … | head`: the reader has all it wanted.
        Err(err) if output::stdout_failure(&err).is_some_and(exit::is_broken_pipe) => ExitCode::SUCCESS,
        Err(err) => {
            match output::stdout_failure(&err) {
                Some(io) => eprintln!("formlog: stdout: {io}"),
                None => eprintln!("formlog: {}", exit::one_line(&err)),
            }
            ExitCode::from(exit::Code::Error as u8)
        }
    }
}
