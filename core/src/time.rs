//! Integer-nanosecond time (docs/RULES.md §3): seconds appear only at the edges.

/// Nanoseconds per second.
#[cfg(test)]
pub const NS_PER_S: u64 = 1_000_000_000;

/// Nanoseconds to seconds, for display and for the physics of one step.
pub fn secs(ns: u64) -> f64 {
    ns as f64 / 1e9
}

/// Signed nanosecond difference `b − a` in seconds.
pub fn secs_between(a: u64, b: u64) -> f64 {
    if b >= a {
        secs(b - a)
    } else {
        -secs(a - b)
    }
}

/// Seconds (from a config file) to nanoseconds, rounded to the nearest nanosecond.
/// `None` for negative or non-finite values.
pub fn ns_from_secs(s: f64) -> Option<u64> {
    if !(0.0..=1.0e9).contains(&s) {
        return None;
    }
    Some(libm::round(s * 1e9) as u64)
}

/// Seconds to nanoseconds for a time already validated (into [0, 10⁹ s]): as
/// [`ns_from_secs`] there, and total beyond it so that a configuration built by hand
/// cannot make it fail: negative times and NaN are 0, times past u64 are u64::MAX.
pub fn ns_saturating(s: f64) -> u64 {
    if s.is_nan() || s <= 0.0 {
        return 0;
    }
    // A float-to-integer cast saturates at u64::MAX.
    libm::round(s * 1e9) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_to_the_nanosecond() {
        assert_eq!(ns_from_secs(0.07), Some(70_000_000));
        assert_eq!(ns_from_secs(65.0), Some(65 * NS_PER_S));
        assert_eq!(ns_from_secs(-1.0), None);
        assert_eq!(ns_saturating(0.07), 70_000_000);
        assert_eq!((ns_saturating(-1.0), ns_saturating(f64::NAN)), (0, 0));
        assert_eq!(ns_saturating(1e30), u64::MAX);
        assert_eq!(secs_between(10, 4), -6e-9);
    }
}
