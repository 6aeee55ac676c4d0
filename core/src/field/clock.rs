//! The devices' clocks of a live capture, as the Centre sees them (it reads none: the
//! Centre's own clock is `runtime::CentreClock`, monotonic run time in ns since the
//! capture's origin). Each device's wire clock differs from it by an offset: with the
//! "synchronized" policy the offset is the origin's Unix-epoch time (every clock is Unix
//! time), with "estimated" it is measured from the ping with the smallest round trip. Both
//! are still measured and logged, so a bad synchronization shows.

use crate::config::field::ClockPolicy;

/// One ping's timing: sent (Centre clock), received and answered (device clock), and the
/// answer received (Centre clock).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingSample {
    /// T1: the ping left the Centre.
    pub sent_ns: u64,
    /// T2: the device received it.
    pub device_received_ns: u64,
    /// T3: the device sent the pong.
    pub device_sent_ns: u64,
    /// T4: the pong reached the Centre.
    pub received_ns: u64,
}

impl PingSample {
    /// The round trip less the device's turnaround, ns.
    pub fn round_trip_ns(&self) -> i128 {
        (self.received_ns as i128 - self.sent_ns as i128)
            - (self.device_sent_ns as i128 - self.device_received_ns as i128)
    }

    /// Device clock minus Centre clock, assuming symmetric paths, ns.
    pub fn offset_ns(&self) -> i128 {
        ((self.device_received_ns as i128 - self.sent_ns as i128)
            + (self.device_sent_ns as i128 - self.received_ns as i128))
            / 2
    }
}

/// One device's clock as the Centre sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeviceClock {
    policy: ClockPolicy,
    /// The offset conversions use: device = centre + offset.
    offset_ns: i128,
    /// The best (smallest round-trip) ping so far.
    best: Option<PingSample>,
    /// How far the Centre's clock moved its origin since `best` was taken (its offset is
    /// this much larger on the moved clock), ns.
    rebased_ns: i128,
}

impl DeviceClock {
    /// A device clock under `policy` for a capture whose origin is `origin_unix_ns`.
    pub fn new(policy: ClockPolicy, origin_unix_ns: u64) -> Self {
        DeviceClock { policy, offset_ns: origin_unix_ns as i128, best: None, rebased_ns: 0 }
    }

    /// Takes a ping's timing; keeps it if its round trip is the smallest so far (with the
    /// "estimated" policy, its offset is then used from now on).
    pub fn observe(&mut self, sample: PingSample) {
        if sample.round_trip_ns() < 0
            || self.best.is_some_and(|b| b.round_trip_ns() <= sample.round_trip_ns())
        {
            return;
        }
        self.best = Some(sample);
        self.rebased_ns = 0;
        if self.policy == ClockPolicy::Estimated {
            self.offset_ns = sample.offset_ns();
        }
    }

    /// The measured offset (device − Centre) and round trip of the best ping, ns.
    pub fn measured(&self) -> Option<(i128, i128)> {
        self.best.map(|b| (b.offset_ns() + self.rebased_ns, b.round_trip_ns()))
    }

    /// The Centre's clock moved its t = 0 to its former `at_ns`: every device time is now
    /// that much further from the Centre's (the start of a capture's run, `Link::start_run`).
    pub fn rebase(&mut self, at_ns: u64) {
        self.offset_ns += at_ns as i128;
        self.rebased_ns += at_ns as i128;
    }

    /// How far the measured offset is from the one in use, ns (0 when estimating).
    pub fn disagreement_ns(&self) -> Option<i128> {
        self.measured().map(|(m, _)| m - self.offset_ns)
    }

    /// A device time as Centre run time; `None` before the origin or beyond u64.
    pub fn to_centre(self, device_ns: u64) -> Option<u64> {
        u64::try_from(device_ns as i128 - self.offset_ns).ok()
    }

    /// A Centre run time on the device's clock (saturating at 0).
    pub fn to_device(self, centre_ns: u64) -> u64 {
        u64::try_from(centre_ns as i128 + self.offset_ns).unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offset_and_round_trip_by_hand() {
        // Device 1000 ns ahead; 30 ns each way; the device takes 5 ns to answer.
        let s = PingSample { sent_ns: 100, device_received_ns: 1130, device_sent_ns: 1135, received_ns: 165 };
        assert_eq!(s.offset_ns(), 1000);
        assert_eq!(s.round_trip_ns(), 60);
    }

    #[test]
    fn estimated_clocks_use_the_fastest_ping_and_convert_both_ways() {
        let mut c = DeviceClock::new(ClockPolicy::Estimated, 0);
        // A slow, asymmetric ping first (offset ((1100 − 0) + (1100 − 20))/2 = 1090), then a
        // fast one (1000).
        c.observe(PingSample { sent_ns: 0, device_received_ns: 1100, device_sent_ns: 1100, received_ns: 20 });
        assert_eq!(c.measured(), Some((1090, 20)));
        c.observe(PingSample { sent_ns: 0, device_received_ns: 1002, device_sent_ns: 1002, received_ns: 4 });
        assert_eq!(c.measured(), Some((1000, 4)));
        c.observe(PingSample { sent_ns: 0, device_received_ns: 1500, device_sent_ns: 1500, received_ns: 90 });
        assert_eq!(c.measured(), Some((1000, 4)), "a slower ping does not replace a faster one");
        assert_eq!(c.to_centre(1250), Some(250));
        assert_eq!(c.to_device(250), 1250);
        assert_eq!(c.to_centre(999), None, "before the origin");
    }

    #[test]
    fn synchronized_clocks_keep_the_origin_and_report_the_disagreement() {
        let mut c = DeviceClock::new(ClockPolicy::Synchronized, 5_000);
        assert_eq!(c.to_device(10), 5_010);
        c.observe(PingSample {
            sent_ns: 0,
            device_received_ns: 5_300,
            device_sent_ns: 5_300,
            received_ns: 0,
        });
        assert_eq!(c.to_device(10), 5_010, "the policy trusts the synchronization");
        assert_eq!(c.disagreement_ns(), Some(300));
    }
}
