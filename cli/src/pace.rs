//! The `--rate` of `record --realtime` and `play` (the pacing itself is core's
//! `runtime::PacedClock`).

use crate::exit::InputError;
use formlog_core::config::limits::{MAX_LIVE_RATE, MIN_LIVE_RATE};

/// Checks `--rate` against its documented limits.
pub(crate) fn check_rate(rate: f64) -> Result<f64, InputError> {
    if (MIN_LIVE_RATE..=MAX_LIVE_RATE).contains(&rate) {
        Ok(rate)
    } else {
        Err(InputError(format!(
            "--rate {rate}: must be in [{MIN_LIVE_RATE}, {MAX_LIVE_RATE}] (× real time; the \
                live-view rate limit)"
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
