//! `formlog record`: simulate a scenario and record every stream to MCAP.

use super::load_scenario;
use crate::cli::RecordArgs;
use crate::exit::Code;
use crate::files::PartialOutput;
use crate::live_view::{viewers_text, LiveView};
use crate::output::progress_bar;
use crate::pace::check_rate;
use formlog_core::recording::{RunEnd, RunInfo, Session, SessionOptions, Threading, BATCH};
use formlog_core::runtime::{PacedClock, Runtime};
use formlog_core::Strategy;
use std::time::Instant;

/// Runs the verb.
pub(crate) fn run(a: RecordArgs) -> anyhow::Result<Code> {
    let cfg = load_scenario(&a.scenario)?;
    let strategy = Strategy::from(a.strategy);
    let rate = check_rate(a.rate)?;
    // Ctrl-C, SIGTERM and SIGHUP end the run early; the recording is then finished validly.
    crate::interrupt::stop_gracefully();
    let live = a.live_view.as_deref().map(LiveView::start).transpose()?;
    let (output, file) = PartialOutput::create(&a.out, a.force)?;
    let info = RunInfo::simulation(&cfg, strategy);
    // Paced, every message goes to the recorder (and the live view) at once.
    let batch = if a.realtime { 1 } else { BATCH };
    // The recorder runs on its own threads (same bytes; the simulation does not wait on it).
    let options =
        SessionOptions::new(Threading::Pipelined { batch }).tapped(live.as_ref().map(LiveView::tap));
    let mut session = Session::start(&a.out, file, &cfg, &info, options)?;
    let bar = progress_bar(cfg.duration_ns() / cfg.delta_ns(), "recording", false);
    #[allow(clippy::disallowed_methods)] // the wall time of the stderr report: RULES §3
    let started = Instant::now();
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
    let ran = formlog_core::sim::run_on(&cfg, strategy, &mut rt, session.sink());
    drop(rt);
    bar.finish_and_clear();
    // A disk that refuses a write keeps the partial file for `formlog recover`.
    let outcome = match ran {
        Ok(outcome) => outcome,
        Err(e) => return Err(output.failed(e.into(), "")),
    };
    let mut live_stats = None;
    let finished = session.finish_then(|| {
        live_stats = live.map(LiveView::finish);
        RunEnd { live_view: live_stats, ..RunEnd::of(&outcome) }
    });
    let recorded = match finished {
        Ok(recorded) => recorded,
        Err(e) => return Err(output.failed(e.into(), "")),
    };
    let messages = recorded.messages;
    output.commit(recorded.file)?;
    let size = std::fs::metadata(&a.out).map(|m| m.len()).unwrap_or(0);
    let wall = started.elapsed().as_secs_f64();
    let simulated = outcome.end_ns as f64 / 1e9;
    eprintln!(
        "recorded {}: {strategy} on {} (seed {}), {simulated:.2} s simulated, {messages} \
            messages, {:.1} MB in {wall:.2} s ({:.0}× real time)",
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
