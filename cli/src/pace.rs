//! Pacing to the wall clock: `record --realtime` and `play` wait until a run or log time
//! is due at R× real time. Pacing only waits; it never changes what is computed.

use crate::exit::InputError;
use formlog_core::config::limits::{MAX_LIVE_RATE, MIN_LIVE_RATE};
use std::time::{Duration, Instant};

/// Longest single sleep: a Ctrl-C is noticed at least this often.
const MAX_SLEEP: Duration = Duration::from_millis(50);

/// Checks `--rate` against its documented limits.
pub fn check_rate(rate: f64) -> Result<f64, InputError> {
    if (MIN_LIVE_RATE..=MAX_LIVE_RATE).contains(&rate) {
        Ok(rate)
    } else {
        Err(InputError(format!(
            "--rate {rate}: must be in [{MIN_LIVE_RATE}, {MAX_LIVE_RATE}] (× real time; the live-view rate limit)"
        )))
    }
}

/// Maps times (ns from `origin_ns`) to wall instants from a start, at `rate`× real time.
pub struct Pacer {
    start: Instant,
    origin_ns: u64,
    rate: f64,
}

impl Pacer {
    /// Time `origin_ns` is due now.
    pub fn new(origin_ns: u64, rate: f64) -> Self {
        Pacer { start: Instant::now(), origin_ns, rate }
    }

    /// How long after the start time `t_ns` is due (times before the origin are due at once).
    pub fn due_after(&self, t_ns: u64) -> Duration {
        Duration::from_secs_f64(t_ns.saturating_sub(self.origin_ns) as f64 / 1e9 / self.rate)
    }

    /// Sleeps until `t_ns` is due, or until `stop()` says so (then false).
    pub fn wait_until(&self, t_ns: u64, stop: impl Fn() -> bool) -> bool {
        let due = self.start + self.due_after(t_ns);
        loop {
            if stop() {
                return false;
            }
            let now = Instant::now();
            if now >= due {
                return true;
            }
            std::thread::sleep((due - now).min(MAX_SLEEP));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_are_due_at_the_rate_from_the_origin() {
        let p = Pacer::new(2_000_000_000, 10.0);
        // 3 s of log time after the origin at 10× real time: 0.3 s of wall time.
        assert_eq!(p.due_after(5_000_000_000), Duration::from_millis(300));
        assert_eq!(p.due_after(2_000_000_000), Duration::ZERO);
        assert_eq!(p.due_after(1_000_000_000), Duration::ZERO);
        let slow = Pacer::new(0, 0.5);
        assert_eq!(slow.due_after(1_000_000_000), Duration::from_secs(2));
    }

    #[test]
    fn a_stop_ends_the_wait_before_the_time_is_due() {
        // Due in about 10⁶ s: only the stop can end this wait.
        let p = Pacer::new(0, MIN_LIVE_RATE);
        assert!(!p.wait_until(100_000_000_000_000, || true));
        assert!(p.wait_until(0, || false));
    }

    #[test]
    fn rates_outside_the_limits_are_refused_naming_the_flag() {
        assert_eq!(check_rate(1.0).unwrap(), 1.0);
        assert_eq!(check_rate(MAX_LIVE_RATE).unwrap(), MAX_LIVE_RATE);
        for r in [0.0, -1.0, MIN_LIVE_RATE / 2.0, MAX_LIVE_RATE * 2.0, f64::NAN, f64::INFINITY] {
            let e = check_rate(r).unwrap_err().to_string();
            assert!(e.starts_with(&format!("--rate {r}:")), "{e}");
        }
    }
}
