//! `formlog record`: simulate a scenario and record every stream to MCAP.

use super::load_scenario;
use crate::cli::RecordArgs;
use crate::exit::Code;
use crate::files::PartialOutput;
use crate::live_view::{viewers_text, LiveView};
use crate::output::progress_bar;
use crate::pace::{check_rate, Pacer};
use formlog_core::recording::pipelined::{Pipelined, BATCH};
use formlog_core::recording::writer::Recorder;
use formlog_core::recording::{EndInfo, RunInfo};
use formlog_core::schemas::Message;
use formlog_core::sink::{Sink, SinkError};
use formlog_core::Strategy;
use indicatif::ProgressBar;
use std::io::{Seek, Write};
use std::time::Instant;

/// The recorder seen by the engine, with a progress bar and a graceful stop on a signal;
/// with `--realtime`, each Δ waits for the wall clock. The recorder runs on its own thread
/// (same bytes; the simulation does not wait on it).
struct Recording<'a, W: Write + Seek + Send + 'static> {
    recorder: Pipelined<W>,
    bar: &'a ProgressBar,
    delta_ns: u64,
    pacer: Option<Pacer>,
    live: Option<&'a LiveView>,
}

impl<W: Write + Seek + Send + 'static> Sink for Recording<'_, W> {
    fn record(&mut self, log: u64, publish: u64, m: &Message) -> Result<(), SinkError> {
        self.recorder.record(log, publish, m)
    }
    fn progress(&mut self, now_ns: u64) {
        if let Some(p) = &self.pacer {
            // A stop request ends the wait; should_stop then ends the run.
            p.wait_until(now_ns, crate::interrupt::requested);
        }
        if now_ns.is_multiple_of(100 * self.delta_ns) {
            self.bar.set_position(now_ns / self.delta_ns);
            if let Some(live) = self.live {
                self.bar.set_message(format!("recording, {}", viewers_text(live.viewers())));
            }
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
    let rate = check_rate(a.rate)?;
    // Ctrl-C, SIGTERM and SIGHUP end the run early; the recording is then finished validly.
    crate::interrupt::stop_gracefully();
    let live = a.live_view.as_deref().map(LiveView::start).transpose()?;
    let (output, file) = PartialOutput::create(&a.out, a.force)?;
    let info = RunInfo::simulation(&cfg, strategy);
    let mut recorder = Recorder::new(&a.out, file, &info, &cfg.to_toml(), cfg.robots.len())?;
    if let Some(l) = &live {
        recorder = recorder.with_tap(l.tap());
    }
    let bar = progress_bar(cfg.duration_ns() / cfg.delta_ns(), "recording", false);
    let started = Instant::now();
    let pacer = a.realtime.then(|| Pacer::new(0, rate));
    // Paced, every message goes to the recorder (and the live view) at once.
    let batch = if a.realtime { 1 } else { BATCH };
    let recorder = Pipelined::with_batches_of(batch, recorder, &a.out);
    let mut sink = Recording { recorder, bar: &bar, delta_ns: cfg.delta_ns(), pacer, live: live.as_ref() };
    let outcome = formlog_core::run(&cfg, strategy, &mut sink)?;
    bar.finish_and_clear();
    let recorder = sink.recorder.drain()?;
    let messages = recorder.messages_written();
    let live_stats = live.map(LiveView::finish);
    let end = EndInfo {
        end_ns: outcome.end_ns,
        interrupted: outcome.interrupted,
        metrics: outcome.metrics.clone(),
        field: None,
        live_view: live_stats,
    };
    let file = recorder.finish_with(end)?;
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
    if let Some(s) = &live_stats {
        eprintln!("{}", crate::live_view::summary(s));
    }
    if outcome.interrupted {
        eprintln!(
            "formlog: interrupted at {simulated:.2} s; {} is complete and valid but ends early",
            a.out.display()
        );
        return Ok(Code::Interrupted);
    }
    Ok(Code::Ok)
}
