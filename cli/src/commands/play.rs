//! `formlog play`: a recording served live to Foxglove, paced by its log time (as
//! `ros2 bag play`), from `--start` seconds after its first message, at `--rate`× real
//! time. It ends at the recording's end; Ctrl-C ends it at once (exit 130).

use crate::cli::PlayArgs;
use crate::exit::{Code, InputError};
use crate::live_view::LiveView;
use crate::pace::check_rate;
use formlog_core::recording::inspect;
use formlog_core::recording::Tap;
use formlog_core::recording::{Item, RecordingReader};
use formlog_core::runtime::{Clock, PacedClock, StopToken};
use std::collections::BTreeSet;

/// Runs the verb.
pub(crate) fn run(a: PlayArgs) -> anyhow::Result<Code> {
    let rate = check_rate(a.rate)?;
    let i = inspect(&a.file)?;
    let (first, last) = (i.start_ns.unwrap_or(0), i.end_ns.unwrap_or(0));
    let from = first + start_offset_ns(a.start, last - first)?;
    let live = LiveView::start(&a.live_view)?;
    eprintln!(
        "playing {}: {:.3} s from {:.3} s at {rate}× real time",
        a.file.display(),
        (last - from) as f64 / 1e9,
        a.start
    );
    let mut tap = live.tap();
    serve(&a.file, from, &PacedClock::new(from, rate), tap.as_mut())?;
    drop(tap);
    eprintln!("{}", crate::live_view::summary(&live.finish()));
    Ok(Code::Ok)
}

/// `--start` in ns after the first message: within [0, the recording's length].
fn start_offset_ns(start_s: f64, length_ns: u64) -> Result<u64, InputError> {
    let length_s = length_ns as f64 / 1e9;
    if (0.0..=length_s).contains(&start_s) {
        Ok(((start_s * 1e9).round() as u64).min(length_ns))
    } else {
        Err(InputError(format!("--start {start_s}: must be in [0, {length_s}] s (the recording's length)")))
    }
}

/// Every message from `from_ns` on, each when due; channels are advertised when first read,
/// so a viewer sees every topic even when playing from the middle.
fn serve(file: &std::path::Path, from_ns: u64, clock: &PacedClock, tap: &mut dyn Tap) -> anyhow::Result<()> {
    let mut reader = RecordingReader::open(file)?;
    let mut announced = BTreeSet::new();
    // Play is not a graceful verb: Ctrl-C exits (130) from inside the wait, so nothing sets this.
    let never = StopToken::new();
    loop {
        let (id, topic, schema, log_time, data) = match reader.next() {
            None => return Ok(()),
            Some(Err(e)) => return Err(e.into()),
            Some(Ok(Item::Message { channel, header, data })) => (
                channel.id,
                channel.topic.clone(),
                channel.schema_name.clone(),
                header.log_time,
                data.to_vec(),
            ),
            Some(Ok(_)) => continue,
        };
        if announced.insert(id) {
            tap.channel(id, &topic, &schema, reader.schema_data(id).unwrap_or_default());
        }
        if log_time >= from_ns {
            clock.wait_until(log_time, &never);
            tap.message(id, log_time, &data);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn start_is_checked_against_the_recordings_length() {
        let len = 5_000_000_000;
        assert_eq!(start_offset_ns(0.0, len).unwrap(), 0);
        assert_eq!(start_offset_ns(2.5, len).unwrap(), 2_500_000_000);
        assert_eq!(start_offset_ns(5.0, len).unwrap(), len);
        for bad in [-0.1, 5.001, f64::NAN, f64::INFINITY] {
            let e = start_offset_ns(bad, len).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--start {bad}: must be in [0, 5] s")), "{e}");
        }
    }
}
