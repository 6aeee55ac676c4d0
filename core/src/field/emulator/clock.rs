//! An emulated device's clock: Unix time shifted by an offset and running fast or slow by a
//! drift, so the Centre's clock estimation can be tested. Emulator time counts ns from the
//! emulator's start on the monotonic clock; wire times are on the device's clock.

/// The wire clock of every emulated device: `unix_at_start + t + offset + drift·t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireClock {
    unix_at_start_ns: u64,
    offset_ns: i64,
    drift: f64,
}

impl WireClock {
    /// A clock `offset_s` ahead of Unix time (behind when negative), gaining `drift_ppm`
    /// millionths of a second per second; `unix_at_start_ns` is Unix time at emulator t = 0.
    pub fn new(unix_at_start_ns: u64, offset_s: f64, drift_ppm: f64) -> Self {
        WireClock { unix_at_start_ns, offset_ns: libm::round(offset_s * 1e9) as i64, drift: drift_ppm * 1e-6 }
    }

    /// Unix time at emulator t = 0, ns.
    pub fn unix_at_start_ns(&self) -> u64 {
        self.unix_at_start_ns
    }

    /// The device clock's reading at emulator time `t_ns` (0 if it would be negative).
    pub fn to_wire(&self, t_ns: u64) -> u64 {
        let drift = libm::round(self.drift * t_ns as f64) as i128;
        let wire = self.unix_at_start_ns as i128 + t_ns as i128 + self.offset_ns as i128 + drift;
        wire.clamp(0, u64::MAX as i128) as u64
    }

    /// The emulator time at which the device clock reads `wire_ns` (0 for a reading
    /// before the emulator started): the inverse of [`WireClock::to_wire`].
    pub fn from_wire(&self, wire_ns: u64) -> u64 {
        let since = wire_ns as i128 - self.unix_at_start_ns as i128 - self.offset_ns as i128;
        if since <= 0 {
            return 0;
        }
        if self.drift == 0.0 {
            return since.min(u64::MAX as i128) as u64;
        }
        libm::round(since as f64 / (1.0 + self.drift)).clamp(0.0, u64::MAX as f64) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const UNIX: u64 = 1_700_000_000_000_000_000;

    #[test]
    fn a_synchronized_clock_is_unix_time_and_converts_exactly() {
        let c = WireClock::new(UNIX, 0.0, 0.0);
        assert_eq!(c.to_wire(0), UNIX);
        assert_eq!(c.to_wire(1_234_567), UNIX + 1_234_567);
        for t in [0, 1, 999_999_999, 3_600_000_000_000] {
            assert_eq!(c.from_wire(c.to_wire(t)), t);
        }
        assert_eq!(c.from_wire(UNIX - 5), 0, "before the start");
    }

    #[test]
    fn offset_and_drift_shift_the_reading() {
        // 0.5 s behind, 100 ppm fast: after 10 s the clock has gained 1 ms.
        let c = WireClock::new(UNIX, -0.5, 100.0);
        assert_eq!(c.to_wire(0), UNIX - 500_000_000);
        assert_eq!(c.to_wire(10_000_000_000), UNIX + 10_000_000_000 - 500_000_000 + 1_000_000);
        for t in [0, 7, 10_000_000_000, 65_000_000_000] {
            assert!(c.from_wire(c.to_wire(t)).abs_diff(t) <= 1, "{t}");
        }
    }
}
