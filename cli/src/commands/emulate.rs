//! `formlog emulate`: play every camera and robot of a scenario's `[field]` on loopback
//! (docs/PROTOCOL.md), optionally recording the truth. The verb only opens files and
//! sockets and wires flags; the emulator is `formlog_core::field` (`Emulator`, `emulate`).

use super::{load_scenario_or, DEFAULT_FIELD_SCENARIO};
use crate::cli::EmulateArgs;
use crate::exit::Code;
use crate::exit::InputError;
use crate::files::{PartialOutput, SyncingFile};
use crate::output::progress_bar;
use formlog_core::config::{camera_name, robot_name, TransportKind};
use formlog_core::field::read_key;
use formlog_core::field::realtime::{self, Scheduling};
use formlog_core::field::WireClock;
use formlog_core::field::{self, Ending, Sockets};
use formlog_core::field::{Emulator, END_MARGIN_NS};
use formlog_core::field::{EmulatorError, EmulatorStats as Stats};
use formlog_core::recording::{RunEnd, RunInfo, Session, SessionOptions, Threading};
use formlog_core::runtime::CentreClock;
use formlog_core::Config;
use formlog_core::{NullSink, Sink};
use std::path::{Path, PathBuf};

/// Runs the verb.
pub(crate) fn run(a: EmulateArgs) -> anyhow::Result<Code> {
    if a.rt_priority > realtime::MAX_PRIORITY {
        let allowed = format!("1–{} (0: the ordinary scheduler)", realtime::MAX_PRIORITY);
        return Err(InputError(format!("--rt-priority {}: allowed {allowed}", a.rt_priority)).into());
    }
    let cfg = load_scenario_or(&a.scenario, DEFAULT_FIELD_SCENARIO)?;
    let wait_ns = super::capture::wait_of(a.wait)?.as_nanos() as u64;
    let played = without(&cfg, &a.without)?;
    let field = played.field.as_ref().ok_or_else(|| EmulatorError::NoField(cfg.name.clone()))?;
    if field.transport == TransportKind::Ros2 {
        return run_ros2(&a, &cfg, wait_ns);
    }
    let key = read_key(&field.key_file)?;
    // Ctrl-C, SIGTERM and SIGHUP end the emulation; the truth recording is then finished validly.
    crate::interrupt::stop_gracefully();
    let sockets = Sockets::bind(field)?;
    // Emulator time: the monotonic clock from now, whose Unix time is the wire clocks' start.
    let clock = CentreClock::start();
    let unix_at_start = clock.origin_unix_ns();
    let mut truth = match &a.truth {
        Some(path) => Some(TruthFile::create(path, a.force, &cfg, unix_at_start)?),
        None => None,
    };
    let faults = &field.faults;
    let wire = WireClock::new(unix_at_start, faults.clock_offset, faults.clock_drift_ppm);
    // Sessions differ between runs: they start from the Unix time of the start.
    let mut emulator = Emulator::new(&played, wire, unix_at_start, key)?;
    if let Scheduling::Normal(Some(why)) = realtime::raise(a.rt_priority) {
        eprintln!(
            "formlog: warning: --rt-priority {}: not raised ({why}); the devices run ordinarily",
            a.rt_priority
        );
    }
    let played = match truth.as_mut() {
        Some(t) => emulate(&mut emulator, &sockets, &clock, &cfg, wait_ns, &mut t.session.sink()),
        None => emulate(&mut emulator, &sockets, &clock, &cfg, wait_ns, &mut NullSink),
    };
    let (ending, stats) = match (played, truth) {
        (Ok(played), t) => {
            truth = t;
            played
        }
        // A disk that refuses the truth's writes keeps its partial file for `formlog recover`.
        (Err(e), Some(t)) => return Err(t.output.failed(e, "")),
        (Err(e), None) => return Err(e),
    };
    let ending = match ending {
        Ended::Runtime(ending) => ending,
        Ended::Unanswered => {
            // Nothing was emulated for anyone: the truth file (still partial) is removed.
            drop(truth);
            return Err(InputError(format!(
                "no Centre said hello within --wait {} s to any of the {} devices of scenario {}: \
                 start `formlog capture` with the same scenario within that time",
                a.wait, stats.devices, cfg.name
            ))
            .into());
        }
    };
    if let Some(t) = truth {
        t.finish(clock.now_ns(), ending == Ending::Stopped)?;
    }
    report(&a, ending, &stats, clock.now_ns())?;
    Ok(if ending == Ending::Stopped { Code::Interrupted } else { Code::Ok })
}

/// `emulate` of a ROS 2 `[field]`: the lab on zenoh, with the same truth file and summary.
#[cfg(feature = "ros2-live")]
fn run_ros2(a: &EmulateArgs, cfg: &Config, wait_ns: u64) -> anyhow::Result<Code> {
    crate::interrupt::stop_gracefully();
    let clock = CentreClock::start();
    let mut truth = match &a.truth {
        Some(path) => Some(TruthFile::create(path, a.force, cfg, clock.origin_unix_ns())?),
        None => None,
    };
    let played = match truth.as_mut() {
        Some(t) => crate::ros2_live::emulate::run(a, cfg, wait_ns, &clock, &mut t.session.sink()),
        None => crate::ros2_live::emulate::run(a, cfg, wait_ns, &clock, &mut NullSink),
    };
    let played = match (played, truth) {
        (Ok(played), t) => {
            truth = t;
            played
        }
        // A disk that refuses the truth's writes keeps its partial file for `formlog recover`.
        (Err(e), Some(t)) => return Err(t.output.failed(e, "")),
        (Err(e), None) => return Err(e),
    };
    let Some((interrupted, stats)) = played else {
        drop(truth);
        return Err(InputError(format!(
            "no Centre joined the ROS 2 graph within --wait {} s: start `formlog capture --scenario {}` within that time",
            a.wait, cfg.name
        ))
        .into());
    };
    if let Some(t) = truth {
        t.finish(clock.now_ns(), interrupted)?;
    }
    eprintln!(
        "emulated {} robots on ROS 2 for {:.1} s ({}): {} frames, {} poses published ({} lost on the channel), {} commands applied (from the Centre's send: p50 {:.3} ms, p99 {:.3} ms)",
        cfg.robots.len(),
        clock.now_ns() as f64 * 1e-9,
        if interrupted { "interrupted" } else { "the Centre left" },
        stats.frames,
        stats.poses,
        stats.lost,
        stats.commands,
        stats.command_delay_ns.p50 as f64 * 1e-6,
        stats.command_delay_ns.p99 as f64 * 1e-6
    );
    if a.json {
        let json = serde_json::json!({ "ending": if interrupted { "interrupted" } else { "centre_left" }, "end_ns": clock.now_ns(), "stats": stats });
        crate::outln!("{json}")?;
    }
    Ok(if interrupted { Code::Interrupted } else { Code::Ok })
}

#[cfg(not(feature = "ros2-live"))]
fn run_ros2(_: &EmulateArgs, cfg: &Config, _: u64) -> anyhow::Result<Code> {
    Err(InputError(format!(
        "{}: field.transport = \"ros2\", but this formlog was built without ROS 2 live; install it with `cargo install --path cli --locked --features ros2-live` (docs/ROS2.md, \"Live\")",
        cfg.name
    ))
    .into())
}

/// The scenario with the `--without` devices left out of its `[field]` (their real
/// counterparts talk to the Centre instead); the truth still records every robot.
fn without(cfg: &Config, names: &[String]) -> anyhow::Result<Config> {
    let mut played = cfg.clone();
    let Some(field) = played.field.as_mut() else { return Ok(played) };
    let listed: Vec<String> = field.devices().into_iter().map(|(name, _)| name).collect();
    if let Some(unknown) = names.iter().find(|n| !listed.contains(n)) {
        return Err(InputError(format!(
            "--without {unknown}: the scenario has no such device; it lists {}",
            listed.join(", ")
        ))
        .into());
    }
    field.cameras.retain(|d| !names.contains(&camera_name(d.id)));
    field.robots.retain(|d| !names.contains(&robot_name(d.id)));
    Ok(played)
}

/// How an emulation ended: as the runtime says, or because no Centre answered in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ended {
    /// The runtime's own ending (goodbye, time up, interrupted).
    Runtime(Ending),
    /// `--wait` passed without any device welcomed.
    Unanswered,
}

/// The run, with a progress line on a terminal (devices, requests, commands); ended early
/// when no device is welcomed within `wait_ns` of the start.
fn emulate(
    emulator: &mut Emulator,
    sockets: &Sockets,
    clock: &CentreClock,
    cfg: &Config,
    wait_ns: u64,
    truth: &mut dyn Sink,
) -> anyhow::Result<(Ended, Stats)> {
    let longest_s = (cfg.duration_ns() + END_MARGIN_NS) / 1_000_000_000;
    let bar = progress_bar(longest_s, "emulating", false);
    let mut unanswered = false;
    let mut watch = |s: &Stats| {
        if s.welcomed == 0 && clock.now_ns() >= wait_ns {
            unanswered = true;
            return false;
        }
        bar.set_position(clock.now_ns() / 1_000_000_000);
        bar.set_message(format!(
            "devices {}/{} · requests {} · commands {} · rejected {}",
            s.welcomed,
            s.devices,
            s.requests,
            s.commands,
            s.rejected_total()
        ));
        !crate::interrupt::stop_token().is_requested()
    };
    let ending = field::emulate(emulator, sockets, clock, truth, &mut watch)?;
    bar.finish_and_clear();
    let ended = if unanswered { Ended::Unanswered } else { Ended::Runtime(ending) };
    Ok((ended, emulator.stats()))
}

/// The `--truth` recording, in its partial file until finished.
struct TruthFile {
    path: PathBuf,
    output: PartialOutput,
    session: Session<SyncingFile>,
}

impl TruthFile {
    fn create(path: &Path, force: bool, cfg: &Config, unix_at_start: u64) -> anyhow::Result<TruthFile> {
        let (output, file) = PartialOutput::create(path, force)?;
        let info = RunInfo::emulation(cfg, unix_at_start);
        let session = Session::start(path, file, cfg, &info, SessionOptions::new(Threading::Direct))?;
        Ok(TruthFile { path: path.to_path_buf(), output, session })
    }

    /// Ends the file and renames it; a disk that refused a write keeps the partial file
    /// (see [`PartialOutput::failed`]).
    fn finish(self, end_ns: u64, interrupted: bool) -> anyhow::Result<()> {
        match self.session.finish(RunEnd::at(end_ns, interrupted)) {
            Ok(recorded) => self.output.commit(recorded.file)?,
            Err(e) => return Err(self.output.failed(e.into(), "")),
        }
        eprintln!("recorded {}: the emulated world's truth", self.path.display());
        Ok(())
    }
}

/// One line on stderr; with --json the stats on stdout.
fn report(a: &EmulateArgs, ending: Ending, stats: &Stats, end_ns: u64) -> anyhow::Result<()> {
    let why = match ending {
        Ending::Goodbye => "the Centre said goodbye",
        Ending::TimeUp => "time up (no goodbye from the Centre)",
        Ending::Stopped => "interrupted",
    };
    eprintln!(
        "emulated {} devices for {:.1} s ({why}): {} requests, {} measurements, {} commands \
            applied, {} watchdog stops, {} datagrams rejected",
        stats.devices,
        end_ns as f64 * 1e-9,
        stats.requests,
        stats.measurements,
        stats.commands,
        stats.watchdog_stops,
        stats.rejected_total()
    );
    if a.json {
        let ending = match ending {
            Ending::Goodbye => "goodbye",
            Ending::TimeUp => "time_up",
            Ending::Stopped => "interrupted",
        };
        let json = serde_json::json!({ "ending": ending, "end_ns": end_ns, "stats": stats });
        crate::outln!("{json}")?;
    }
    Ok(())
}
