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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_to_the_nanosecond() {
        assert_eq!(ns_from_secs(0.07), Some(70_000_000));
        assert_eq!(ns_from_secs(65.0), Some(65 * NS_PER_S));
        assert_eq!(ns_from_secs(-1.0), None);
        assert_eq!(secs_between(10, 4), -6e-9);
    }
}
