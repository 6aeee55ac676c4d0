//! `formlog record`: simulate a scenario and record every stream to MCAP.

use super::load_scenario;
use crate::cli::RecordArgs;
use crate::exit::Code;
use crate::files::PartialOutput;
use crate::live_view::{viewers_text, LiveView};
use crate::output::progress_bar;
use crate::pace::check_rate;
use formlog_core::recording::Recorder;
use formlog_core::recording::{EndInfo, RunInfo};
use formlog_core::recording::{Pipelined, BATCH};
use formlog_core::runtime::{PacedClock, RunSink, Runtime};
use formlog_core::Strategy;
use std::time::Instant;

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
    let mut recorder = Recorder::for_run(&a.out, file, &cfg, &info)?;
    if let Some(l) = &live {
        recorder = recorder.with_tap(l.tap());
    }
    let bar = progress_bar(cfg.duration_ns() / cfg.delta_ns(), "recording", false);
    #[allow(clippy::disallowed_methods)] // the wall time of the stderr report: RULES §3
    let started = Instant::now();
    // Paced, every message goes to the recorder (and the live view) at once.
    let batch = if a.realtime { 1 } else { BATCH };
    // The recorder runs on its own thread (same bytes; the simulation does not wait on it).
    let mut recorder = Pipelined::with_batches_of(batch, recorder, &a.out);
    let delta_ns = cfg.delta_ns();
    let mut show = |now_ns: u64| {
        if now_ns.is_multiple_of(100 * delta_ns) {
            bar.set_position(now_ns / delta_ns);
            if let Some(live) = &live {
                bar.set_message(format!("recording, {}", viewers_text(live.viewers())));
            }
        }
    };
    let rt = if a.realtime { Runtime::new(PacedClock::new(0, rate)) } else { Runtime::simulated() };
    let mut rt = rt.stopped_by(crate::interrupt::stop_token()).observed_by(&mut show);
    let outcome = formlog_core::sim::run_on(&cfg, strategy, &mut rt, &mut RunSink::new(&mut recorder))?;
    drop(rt);
    bar.finish_and_clear();
    let recorder = recorder.drain()?;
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
