//! `formlog record`: simulate a scenario and record every stream to MCAP.

use super::load_scenario;
use crate::cli::RecordArgs;
use crate::exit::Code;
use crate::files::PartialOutput;
use crate::output::progress_bar;
use formlog_core::recording::pipelined::Pipelined;
use formlog_core::recording::writer::Recorder;
use formlog_core::recording::RunInfo;
use formlog_core::schemas::Message;
use formlog_core::sink::{Sink, SinkError};
use formlog_core::Strategy;
use indicatif::ProgressBar;
use std::io::{Seek, Write};
use std::time::Instant;

/// The recorder seen by the engine, with a progress bar and a graceful stop on a signal.
/// The recorder runs on its own thread (same bytes, the simulation does not wait on it).
struct Recording<'a, W: Write + Seek + Send + 'static> {
    recorder: Pipelined<W>,
    bar: &'a ProgressBar,
    delta_ns: u64,
}

impl<W: Write + Seek + Send + 'static> Sink for Recording<'_, W> {
    fn record(&mut self, log: u64, publish: u64, m: &Message) -> Result<(), SinkError> {
        self.recorder.record(log, publish, m)
    }
    fn progress(&mut self, now_ns: u64) {
        if now_ns.is_multiple_of(100 * self.delta_ns) {
            self.bar.set_position(now_ns / self.delta_ns);
        }
    }
    fn should_stop(&self) -> bool {
        crate::interrupt::requested()
    }
}

/// Runs the verb.
pub fn run(a: RecordArgs) -> anyhow::Result<Code> {
    let cfg = load_scenario(&a.scenario)?;
    let strategy: Strategy = a.strategy.parse()?;
    // Ctrl-C, SIGTERM and SIGHUP end the run early; the recording is then finished validly.
    crate::interrupt::stop_gracefully();
    let (output, file) = PartialOutput::create(&a.out, a.force)?;
    let info = RunInfo::simulation(&cfg, strategy);
    let recorder = Recorder::new(&a.out, file, &info, &cfg.to_toml(), cfg.robots.len())?;
    let bar = progress_bar(cfg.duration_ns() / cfg.delta_ns(), "recording", false);
    let started = Instant::now();
    let mut sink =
        Recording { recorder: Pipelined::start(recorder, &a.out), bar: &bar, delta_ns: cfg.delta_ns() };
    let outcome = formlog_core::run(&cfg, strategy, &mut sink)?;
    bar.finish_and_clear();
    let (file, messages) = sink.recorder.finish_run(&outcome)?;
    output.commit(file)?;
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    let wall = started.elapsed().as_secs_f64();
    let simulated = outcome.end_ns as f64 / 1e9;
    eprintln!(
        "recorded {}: {strategy} on {} (seed {}), {simulated:.2} s simulated, {messages} messages, {:.1} MB in {wall:.2} s ({:.0}× real time)",
        a.out.display(),
        cfg.name,
        cfg.run.seed,
        size as f64 / 1e6,
        simulated / wall.max(1e-9)
    );
    if outcome.interrupted {
        eprintln!(
            "formlog: interrupted at {simulated:.2} s; {} is complete and valid but ends early",
            a.out.display()
        );
        return Ok(Code::Interrupted);
    }
    Ok(Code::Ok)
}
