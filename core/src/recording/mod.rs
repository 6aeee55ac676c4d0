//! Recordings (docs/RULES.md §4): the MCAP writer, the streaming reader and recovery.
//!
//! A recording is MCAP with `json` messages, `jsonschema` schemas generated from the
//! types in `formlog-schemas`, zstd chunks closed at least every second of log time (every half second in a capture:
//! [`writer::FIELD_CHUNK_PERIOD_NS`]), and
//! a full summary. Run metadata lives in the Metadata record [`RUN_METADATA`]; the run's
//! end state and metrics in [`END_METADATA`], so `info` answers from the summary alone.

pub(crate) mod inspect;
pub(crate) mod jsondiff;
pub(crate) mod pipelined;
pub(crate) mod queued;
pub(crate) mod readahead;
pub(crate) mod reader;
pub(crate) mod recover;
pub(crate) mod replay;
pub(crate) mod session;
pub(crate) mod tap;
pub(crate) mod writer;

pub use inspect::{inspect, truth_metrics, Inspection};
pub use pipelined::BATCH;
pub use queued::{QueueFull, QUEUE_CAPACITY};
pub use reader::{formlog_run_info, parse_message, read_summary, ChannelInfo, Item, RecordingReader};
pub use recover::recover;
pub use replay::{reexecute, source, Divergence, ReplayError, ReplayReport, Source};
pub use session::{record_simulation, Recorded, RunEnd, Session, SessionOptions, Threading};
pub use tap::Tap;
pub use writer::RecordRunError;

use formlog_schemas::FORMAT_VERSION;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Name of the run metadata record.
pub const RUN_METADATA: &str = "formlog.run";
/// Name of the metadata record written when a recording is finished.
pub const END_METADATA: &str = "formlog.end";
/// Name of the scenario attachment.
pub const SCENARIO_ATTACHMENT: &str = "scenario.toml";
/// Foxglove topics: true, estimated and reference poses of every robot.
pub const VIZ_TRUTH: &str = "/viz/truth";
/// See [`VIZ_TRUTH`].
pub const VIZ_ESTIMATE: &str = "/viz/estimate";
/// See [`VIZ_TRUTH`].
pub const VIZ_REFERENCE: &str = "/viz/reference";

/// A recording cannot be read (or written). Displays as one line naming the file; a
/// variant with a `source` says only its own part, and the cause follows in the error's
/// chain (the binary joins the chain into one line).
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file cannot be opened, read or written; the OS reason is the source.
    #[error("{path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Zero bytes.
    #[error("{path}: empty file; expected an MCAP recording")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// A directory where a recording was expected.
    #[error("{path}: is a directory; expected an MCAP recording")]
    IsDirectory {
        /// The path.
        path: PathBuf,
    },
    /// The file does not start with the MCAP magic.
    #[error("{path}: not an MCAP file (no MCAP magic at the start)")]
    NotMcap {
        /// The file.
        path: PathBuf,
    },
    /// The file ends early (for example a recorder that was killed).
    #[error("{path}: truncated MCAP ({detail}); `formlog recover` salvages its complete messages")]
    Truncated {
        /// The file.
        path: PathBuf,
        /// What was cut.
        detail: String,
    },
    /// A record fails its CRC or does not parse.
    #[error("{path}: corrupt MCAP ({detail}); `formlog recover` salvages the intact chunks")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is corrupt.
        detail: String,
    },
    /// A valid MCAP that formlog did not write (no `formlog.run` metadata).
    #[error("{path}: not a formlog recording (no formlog.run metadata)")]
    Foreign {
        /// The file.
        path: PathBuf,
    },
    /// A recording from an older formlog, whose log contract this build does not read.
    #[error(
        "{path}: written by an older formlog (format_version {found}; this build reads \
            {supported}); formlog {reader} reads it"
    )]
    OlderFormat {
        /// The file.
        path: PathBuf,
        /// The recording's version.
        found: u32,
        /// Ours.
        supported: u32,
        /// The formlog release line that reads it.
        reader: &'static str,
    },
    /// A recording from a newer formlog.
    #[error(
        "{path}: format_version {found} is newer than this build supports ({supported}); upgrade formlog"
    )]
    NewerFormat {
        /// The file.
        path: PathBuf,
        /// The recording's version.
        found: u32,
        /// Ours.
        supported: u32,
    },
    /// The run metadata is unusable.
    #[error("{path}: bad formlog.run metadata: {detail}")]
    BadMetadata {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// Writing the MCAP failed; the writer's error is the source (for an I/O failure,
    /// mcap's generic wrapper with the OS reason as its own source).
    #[error("{path}: cannot write")]
    Write {
        /// The file being written.
        path: PathBuf,
        /// Why.
        source: mcap::McapError,
    },
}

impl LogError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        LogError::Io { path: path.to_path_buf(), source }
    }
}

/// Where a derived recording came from (counterfactual resimulation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// SHA-256 of the source recording, hex.
    pub source_sha256: String,
    /// The source recording's strategy.
    pub source_strategy: String,
    /// The `--set` overrides applied.
    pub overrides: Vec<String>,
    /// For a field source: the world it was resimulated on, calibrated from it (the fit
    /// check's verdict and the methods, docs/CALIBRATION.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration: Option<String>,
}

impl Provenance {
    /// The provenance of a recording derived from `source` (whose strategy was
    /// `source_strategy`) with `overrides`: the one place a derived recording's origin is
    /// made, by re-execution with `--out` and by resimulation alike.
    pub fn of(source: &Path, source_strategy: &str, overrides: &[String]) -> Result<Self, LogError> {
        Provenance::of_files(&[source.to_path_buf()], source_strategy, overrides)
    }

    /// [`Provenance::of`] a source made of several files (a bag split into files): one
    /// SHA-256 over all their bytes, in the order given.
    pub fn of_files(
        sources: &[PathBuf],
        source_strategy: &str,
        overrides: &[String],
    ) -> Result<Self, LogError> {
        use sha2::{Digest, Sha256};
        let mut hash = Sha256::new();
        for source in sources {
            let mut file = std::fs::File::open(source).map_err(|e| LogError::io(source, e))?;
            std::io::copy(&mut file, &mut hash).map_err(|e| LogError::io(source, e))?;
        }
        Ok(Provenance {
            source_sha256: hash.finalize().iter().map(|b| format!("{b:02x}")).collect(),
            source_strategy: source_strategy.to_string(),
            overrides: overrides.to_vec(),
            calibration: None,
        })
    }
}

/// What produced a recording's world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WorldKind {
    /// formlog's simulated world: its configuration and seed rebuild it exactly.
    Simulation,
    /// Real (or emulated) devices on a network: only re-execution is possible.
    Field,
    /// The true world of `formlog emulate` (`--truth`): true poses and commands as applied,
    /// no Centre.
    Emulation,
    /// A lab's ROS 2 bag made a recording by `formlog import`: its poses as measurements,
    /// its `cmd_vel` as commands, the scenario's formation as references; no Centre.
    Imported,
}

impl WorldKind {
    /// The name written in `formlog.run`.
    pub fn name(self) -> &'static str {
        match self {
            WorldKind::Simulation => "simulation",
            WorldKind::Field => "field",
            WorldKind::Emulation => "emulation",
            WorldKind::Imported => "imported",
        }
    }
}

impl std::str::FromStr for WorldKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "simulation" => Ok(WorldKind::Simulation),
            "field" => Ok(WorldKind::Field),
            "emulation" => Ok(WorldKind::Emulation),
            "imported" => Ok(WorldKind::Imported),
            other => {
                Err(format!("unknown world `{other}`; allowed are simulation, field, emulation, imported"))
            }
        }
    }
}

/// The run metadata (`formlog.run`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// Log contract version.
    pub format_version: u32,
    /// The formlog build that wrote it.
    pub formlog_version: String,
    /// What produced the world.
    pub world: WorldKind,
    /// The run's origin t = 0 as Unix-epoch ns (0 for simulation, whose clock is its own).
    pub origin_unix_ns: u64,
    /// periodic, centralized or decentralized.
    pub strategy: String,
    /// The run's seed.
    pub seed: u64,
    /// The scenario's name.
    pub scenario_name: String,
    /// The effective configuration, as JSON.
    pub scenario: serde_json::Value,
    /// For derived recordings: the source.
    pub provenance: Option<Provenance>,
}

impl RunInfo {
    /// The metadata of a simulated run of `cfg`.
    pub fn simulation(cfg: &crate::Config, strategy: crate::Strategy) -> Self {
        RunInfo {
            format_version: FORMAT_VERSION,
            formlog_version: env!("CARGO_PKG_VERSION").to_string(),
            world: WorldKind::Simulation,
            origin_unix_ns: 0,
            strategy: strategy.name().into(),
            seed: cfg.run.seed,
            scenario_name: cfg.name.clone(),
            scenario: serde_json::to_value(cfg).expect("config serializes"),
            provenance: None,
        }
    }

    /// The metadata of a live capture of `cfg` whose t = 0 is `origin_unix_ns`.
    pub fn field(cfg: &crate::Config, strategy: crate::Strategy, origin_unix_ns: u64) -> Self {
        RunInfo { world: WorldKind::Field, origin_unix_ns, ..RunInfo::simulation(cfg, strategy) }
    }

    /// The metadata of `formlog emulate`'s truth of `cfg`, whose t = 0 is `origin_unix_ns`:
    /// no Centre runs there, so it has no strategy (the capture beside it has one).
    pub fn emulation(cfg: &crate::Config, origin_unix_ns: u64) -> Self {
        RunInfo {
            world: WorldKind::Emulation,
            origin_unix_ns,
            strategy: "none".into(),
            ..RunInfo::simulation(cfg, crate::Strategy::Periodic)
        }
    }

    /// As MCAP metadata (string map; nested values as JSON text).
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("format_version".into(), self.format_version.to_string());
        m.insert("formlog_version".into(), self.formlog_version.clone());
        m.insert("world".into(), self.world.name().into());
        m.insert("origin_unix_ns".into(), self.origin_unix_ns.to_string());
        m.insert("strategy".into(), self.strategy.clone());
        m.insert("seed".into(), self.seed.to_string());
        m.insert("scenario_name".into(), self.scenario_name.clone());
        m.insert("scenario".into(), self.scenario.to_string());
        if let Some(p) = &self.provenance {
            m.insert("provenance".into(), serde_json::to_string(p).expect("provenance serializes"));
        }
        m
    }

    /// From MCAP metadata; refuses a newer format_version. An older one is read as far as
    /// its metadata goes (for `info` and `diff`); [`RunInfo::require_current`] refuses it
    /// where the log contract itself matters.
    pub fn from_metadata(path: &Path, m: &BTreeMap<String, String>) -> Result<Self, LogError> {
        let bad = |detail: String| LogError::BadMetadata { path: path.to_path_buf(), detail };
        let get = |k: &str| m.get(k).ok_or_else(|| bad(format!("missing key `{k}`")));
        let format_version: u32 =
            get("format_version")?.parse().map_err(|_| bad("format_version is not a number".into()))?;
        if format_version > FORMAT_VERSION {
            return Err(LogError::NewerFormat {
                path: path.to_path_buf(),
                found: format_version,
                supported: FORMAT_VERSION,
            });
        }
        Ok(RunInfo {
            format_version,
            formlog_version: get("formlog_version")?.clone(),
            world: get("world")?.parse().map_err(bad)?,
            // Format 1 had no origin: its runs were all simulated, from 0.
            origin_unix_ns: match m.get("origin_unix_ns") {
                None if format_version < 2 => 0,
                _ => get("origin_unix_ns")?
                    .parse()
                    .map_err(|_| bad("origin_unix_ns is not a number".into()))?,
            },
            strategy: get("strategy")?.clone(),
            seed: get("seed")?.parse().map_err(|_| bad("seed is not a number".into()))?,
            scenario_name: get("scenario_name")?.clone(),
            scenario: serde_json::from_str(get("scenario")?)
                .map_err(|e| bad(format!("scenario is not JSON: {e}")))?,
            provenance: match m.get("provenance") {
                Some(p) => Some(serde_json::from_str(p).map_err(|e| bad(format!("provenance: {e}")))?),
                None => None,
            },
        })
    }

    /// Refuses a recording of an older log contract, naming the release that reads it.
    pub fn require_current(&self, path: &Path) -> Result<(), LogError> {
        if self.format_version >= FORMAT_VERSION {
            return Ok(());
        }
        Err(LogError::OlderFormat {
            path: path.to_path_buf(),
            found: self.format_version,
            supported: FORMAT_VERSION,
            reader: reader_of(self.format_version),
        })
    }

    /// The recorded configuration, validated.
    pub fn config(&self, path: &Path) -> Result<crate::Config, LogError> {
        let cfg: crate::Config = serde_json::from_value(self.scenario.clone()).map_err(|e| {
            LogError::BadMetadata { path: path.to_path_buf(), detail: format!("scenario: {e}") }
        })?;
        cfg.validate()
            .map_err(|e| LogError::BadMetadata { path: path.to_path_buf(), detail: e.to_string() })?;
        Ok(cfg)
    }
}

/// The end state of a recording (`formlog.end`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EndInfo {
    /// Simulated time reached, ns.
    pub end_ns: u64,
    /// True when the run was stopped early (Ctrl-C).
    pub interrupted: bool,
    /// The run's metrics.
    pub metrics: crate::metrics::RunMetrics,
    /// For a live capture: tick lateness, the recorder queue's high-water mark, rejected
    /// datagrams by reason, silent robots, the devices' clock offsets.
    pub field: Option<formlog_schemas::end::FieldReport>,
    /// With `--live-view`: viewers seen at most, messages published and dropped (an
    /// optional key: recordings without it read as before).
    pub live_view: Option<formlog_schemas::end::LiveViewStats>,
}

impl EndInfo {
    /// As MCAP metadata.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("end_ns".into(), self.end_ns.to_string());
        m.insert("interrupted".into(), self.interrupted.to_string());
        m.insert("metrics".into(), serde_json::to_string(&self.metrics).expect("metrics serialize"));
        if let Some(field) = &self.field {
            m.insert("field".into(), serde_json::to_string(field).expect("reports serialize"));
        }
        if let Some(live) = &self.live_view {
            m.insert("live_view".into(), serde_json::to_string(live).expect("counts serialize"));
        }
        m
    }

    /// From MCAP metadata (`None` if unusable).
    pub fn from_metadata(m: &BTreeMap<String, String>) -> Option<Self> {
        Some(EndInfo {
            end_ns: m.get("end_ns")?.parse().ok()?,
            interrupted: m.get("interrupted")?.parse().ok()?,
            metrics: serde_json::from_str(m.get("metrics")?).ok()?,
            field: m.get("field").and_then(|f| serde_json::from_str(f).ok()),
            live_view: m.get("live_view").and_then(|l| serde_json::from_str(l).ok()),
        })
    }
}

/// The formlog release that reads a recording of an older format: format 1 was 0.1's;
/// formats 2 and 3 were written by 0.2.0 before the link topics and `[safety]` of format
/// 4, and a build reads only its own format.
fn reader_of(format_version: u32) -> &'static str {
    match format_version {
        0 | 1 => "0.1",
        2 => "0.2.0 (its builds of format 2)",
        _ => "0.2.0 (its builds of format 3)",
    }
}
