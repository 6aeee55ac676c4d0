//! The command-line surface (DESIGN.md §6): clap structs only.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// Record, replay and compare self-triggered formation-control experiments.
#[derive(Debug, Parser)]
#[command(
    name = "formlog",
    version,
    about,
    long_about = None,
    after_help = "Exit codes: 0 success / identical, 1 differences found (replay, diff; recover: nothing \
                  salvaged), 2 usage or input error, 3 finished with data loss (recover), 130 interrupted.\n\
                  Start with `formlog compare`; docs/ARCHITECTURE.md explains the rest."
)]
pub struct Cli {
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The verbs.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run strategies on one scenario and seed and print the paper's Table 1 (or, with
    /// --runs, Table 2).
    Compare(CompareArgs),
    /// Simulate a scenario and record every stream to MCAP.
    Record(RecordArgs),
    /// Summarize a recording: duration, topics, run metadata and metrics.
    Info(InfoArgs),
    /// Print a recording's messages as ndjson or csv.
    Cat(CatArgs),
    /// Salvage the complete messages of a truncated or corrupt recording.
    Recover(RecoverArgs),
    /// Re-execute a recording (verify it), or resimulate it with another strategy.
    Replay(ReplayArgs),
    /// Draw a recording's figures (trajectories, velocities, Lyapunov) as SVG.
    Plot(PlotArgs),
    /// Compare two recordings message by message.
    Diff(DiffArgs),
    /// Work with scenarios.
    #[command(subcommand)]
    Scenario(ScenarioCommand),
    /// Play every camera and robot of a scenario's [field] on loopback, for a capture.
    Emulate(EmulateArgs),
}

/// `formlog emulate`.
#[derive(Debug, Args)]
pub struct EmulateArgs {
    /// Scenario (with a [field] section, e.g. field-loopback), seed and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Also record the true poses and the commands as applied (.mcap).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Overwrite an existing --truth file.
    #[arg(long)]
    pub force: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `formlog record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Scenario, seed and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Trigger strategy: periodic, centralized or decentralized.
    #[arg(long, default_value = "centralized")]
    pub strategy: String,
    /// The recording to write (.mcap).
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
}

/// `formlog info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The recording.
    pub file: PathBuf,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Output format of `cat`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CatFormat {
    /// One JSON object per line: topic, log_time_ns, message.
    Ndjson,
    /// Per topic: a header of flattened field names, then a row per message.
    Csv,
}

/// `formlog cat`.
#[derive(Debug, Args)]
pub struct CatArgs {
    /// The recording.
    pub file: PathBuf,
    /// Only these topics (repeatable).
    #[arg(long = "topic")]
    pub topics: Vec<String>,
    /// Output format.
    #[arg(long, value_enum, default_value_t = CatFormat::Ndjson)]
    pub format: CatFormat,
    /// Only messages at or after this many seconds from the recording's first message.
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<f64>,
    /// Only messages before this many seconds from the recording's first message.
    #[arg(long, allow_hyphen_values = true)]
    pub end: Option<f64>,
}

/// `formlog replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording.
    pub file: PathBuf,
    /// Resimulate with this strategy (a counterfactual) instead of re-executing.
    #[arg(long)]
    pub strategy: Option<String>,
    /// Resimulate with this scenario key overridden (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Write the replayed (re-execution) or new (resimulation) recording here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Overwrite an existing --out file.
    #[arg(long)]
    pub force: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `formlog diff`.
#[derive(Debug, Args)]
pub struct DiffArgs {
    /// The first recording (A).
    pub a: PathBuf,
    /// The second recording (B).
    pub b: PathBuf,
    /// Only these topics (repeatable).
    #[arg(long = "topic")]
    pub topics: Vec<String>,
    /// Numbers within this absolute difference are equal.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub abs_tol: f64,
    /// Numbers within this fraction of the larger magnitude are equal.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub rel_tol: f64,
    /// Skip this field path, e.g. covariance or state.x; log_time_ns skips log times (repeatable).
    #[arg(long = "ignore", value_name = "FIELD")]
    pub ignore: Vec<String>,
    /// Do not compare the channels' schemas (name, encoding, content).
    #[arg(long)]
    pub ignore_schemas: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// `formlog plot`.
#[derive(Debug, Args)]
pub struct PlotArgs {
    /// The recording.
    pub file: PathBuf,
    /// Directory to write the SVG figures into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

/// `formlog recover`.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The broken recording.
    pub broken: PathBuf,
    /// Where to write the salvaged recording.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite an existing file.
    #[arg(long)]
    pub force: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Which scenario, seed and overrides.
#[derive(Debug, Args, Clone)]
pub struct ScenarioArgs {
    /// A built-in scenario (paper-lab, paper-sim) or a scenario .toml file [default: paper-lab].
    #[arg(long)]
    pub scenario: Option<String>,
    /// Seed of every random draw (overrides run.seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override a scenario key, e.g. --set controller.v0=2e-4 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

/// `formlog compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// A recording (.mcap): resimulate its world with each strategy (A/B from a recording).
    pub recording: Option<PathBuf>,
    /// Scenario, seed and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Strategies to run, comma-separated.
    #[arg(long, default_value = "periodic,centralized,decentralized", value_delimiter = ',')]
    pub strategies: Vec<String>,
    /// Statistical study: this many runs with random initial poses (Table 2).
    #[arg(long)]
    pub runs: Option<u64>,
    /// With --runs: initial positions are drawn within this many metres of F1..F3
    /// [default: 2].
    #[arg(long, allow_hyphen_values = true)]
    pub radius: Option<f64>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also write SVG figures overlaying the strategies into this directory.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
}

/// `formlog scenario ...`.
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// Print a built-in scenario as a complete, commented TOML file.
    Show {
        /// paper-lab or paper-sim.
        name: String,
    },
    /// List the built-in scenarios.
    List,
}
