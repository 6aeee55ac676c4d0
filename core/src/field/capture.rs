//! A whole live capture: wait for every device's hello, measure the clocks, run the Centre
//! against the [`LiveWorld`], and on every way out stop the robots and say goodbye.

use crate::config::Config;
use crate::controller::centre::Centre;
use crate::controller::trigger::Strategy;
use crate::field::link::{missing, Link};
use crate::field::live::LiveWorld;
use crate::runtime::{drive, RunOutcome, RunSink, Runtime, StopToken};
use crate::sink::{Sink, SinkError};
use std::time::Duration;

/// Why a capture could not run or stopped.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// Some devices never said hello.
    #[error("--wait {wait_s} s: no hello from {}; check they run and send to \
        field.centre", missing.join(", "))]
    Missing {
        /// How long it waited, s.
        wait_s: f64,
        /// Their names.
        missing: Vec<String>,
    },
    /// Stopped by Ctrl-C before the run began.
    #[error("interrupted while waiting for the devices")]
    Interrupted,
    /// The recording failed (the robots were stopped).
    #[error(transparent)]
    Sink(#[from] SinkError),
}

/// Waits until every device has said hello (answering each), for at most `wait`.
pub fn await_devices(link: &mut Link, wait: Duration, stop: &StopToken) -> Result<(), CaptureError> {
    let deadline = link.clock().now_ns() + wait.as_nanos() as u64;
    while !missing(&link.devices).is_empty() {
        if stop.is_requested() {
            return Err(CaptureError::Interrupted);
        }
        let now = link.clock().now_ns();
        if now >= deadline {
            link.goodbye();
            return Err(CaptureError::Missing {
                wait_s: wait.as_secs_f64(),
                missing: missing(&link.devices),
            });
        }
        link.receive_early(Duration::from_nanos(deadline - now).min(Duration::from_millis(20)));
    }
    Ok(())
}

/// Pings every device `rounds` times, 20 ms apart, so each clock has a best round trip
/// before the run starts.
pub fn probe_clocks(link: &mut Link, rounds: usize) {
    for _ in 0..rounds {
        for i in 0..link.devices.len() {
            link.ping(i);
        }
        let until = link.clock().now_ns() + 20_000_000;
        while link.clock().now_ns() < until {
            link.receive_early(Duration::from_millis(5));
        }
    }
}

/// What a capture produced besides the recording.
#[derive(Debug)]
pub struct Capture {
    /// The run (metrics, end, interrupted) or how it failed.
    pub outcome: Result<RunOutcome, SinkError>,
    /// The world after the run: lateness, rejected datagrams, silent robots.
    pub world: LiveWorld,
    /// Robots that acknowledged no stop within 1 s.
    pub unstopped: Vec<u32>,
}

/// Runs the Centre against the devices from the run's start ([`Link::start_run`], now unless
/// it was called before) until the run's end (or the runtime's stop), every message through `out`; then stops every robot (recorded through `out` too,
/// so `formlog.end` counts from one place) and says goodbye — also when the run failed.
pub fn run(
    cfg: &Config,
    strategy: Strategy,
    mut link: Link,
    rt: &mut Runtime<'_>,
    out: &mut RunSink<'_>,
) -> Capture {
    // The run's t = 0 (`formlog capture` moved it there before its recording began, to
    // record that origin).
    let start = link.start_run();
    let early = link.take_early_records();
    let mut world = LiveWorld::new(link);
    if let Err(e) = early.into_iter().try_for_each(|(at, m)| out.record(at, at, &m)) {
        let unstopped = world.stop_robots(&mut &mut *out);
        return Capture { outcome: Err(e), world, unstopped };
    }
    let mut centre = Centre::new(cfg, strategy);
    let outcome = drive(&mut centre, &mut world, start, rt, out);
    let unstopped = world.stop_robots(&mut &mut *out);
    Capture { outcome, world, unstopped }
}
