//! The faults `formlog emulate` injects into what its devices send (`[field.faults]`):
//! extra delay and jitter, reordering, duplication, corruption and replayed sequence
//! numbers, drawn per datagram from the run's seed; and when a device is silent or stalled.
//! Loss and the channel's own delay are [`crate::sim::devices::Devices::transmit`]'s.

use crate::config::field::FaultsConfig;
use crate::sim::noise::{DrawKey, Noise, Stream};
use crate::time::ns_saturating;

/// One datagram as it will be put on the socket: when, and which bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Departure {
    /// Emulator time, ns.
    pub at_ns: u64,
    /// The bytes.
    pub bytes: Vec<u8>,
}

/// What was injected so far, for the summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FaultCounts {
    /// Datagrams held back to be overtaken.
    pub reordered: u64,
    /// Datagrams held up by a burst (with the ones queued behind them, not counted).
    pub bursts: u64,
    /// Datagrams sent twice.
    pub duplicated: u64,
    /// Datagrams with a flipped byte.
    pub corrupted: u64,
    /// Old datagrams sent again.
    pub replayed: u64,
    /// Copies sent by `repeat`.
    pub repeated: u64,
    /// Datagrams from the stranger.
    pub stranger: u64,
}

/// The seeded fault injector of one emulator run.
#[derive(Debug, Clone)]
pub struct Faults {
    cfg: FaultsConfig,
    noise: Noise,
    drawn: u64,
    /// What was injected.
    pub counts: FaultCounts,
}

/// A fault's time, ns: exact for a validated `[field.faults]` (times in [0, 1 h]), and
/// saturated for one built by hand (a negative time is 0), never a panic.
fn ns(s: f64) -> u64 {
    ns_saturating(s)
}

impl Faults {
    /// The injector of a validated `[field.faults]`, seeded with `seed`.
    pub fn new(cfg: &FaultsConfig, seed: u64) -> Self {
        Faults { cfg: cfg.clone(), noise: Noise::new(seed), drawn: 0, counts: FaultCounts::default() }
    }

    /// The datagram `bytes`, out of the channel at `delivered_ns` (and numbered then), as it
    /// leaves: delayed, jittered, maybe held back, corrupted or doubled, and maybe followed
    /// by the device's `previous` datagram again. Delays are drawn apart, but a datagram
    /// does not leave before `in_order_ns` (its device's previous one out of the faults:
    /// the Centre refuses a sequence number below one it has seen), so what a fault holds
    /// up the device's later datagrams queue behind; only the reorder fault breaks the
    /// order. Also returns the new `in_order_ns`.
    pub fn shape(
        &mut self,
        delivered_ns: u64,
        in_order_ns: u64,
        mut bytes: Vec<u8>,
        previous: Option<&[u8]>,
    ) -> (Vec<Departure>, u64) {
        // Draws are addressed by the datagram's number: the n-th datagram of a run meets the
        // same faults whatever the others met.
        self.drawn += 1;
        let key = DrawKey { stream: Stream::Faults, robot: 0, channel: 0, instant: self.drawn };
        // The seventh draw (bursts) came later: the first six are the same with it or without.
        let [u_jitter, u_reorder, u_corrupt, u_byte, u_duplicate, u_replay, u_burst] =
            self.noise.uniforms::<7>(key);
        let c = &self.cfg;
        let burst = if u_burst < c.burst {
            self.counts.bursts += 1;
            ns(c.burst_delay)
        } else {
            0
        };
        let jitter = libm::floor(u_jitter * ns(c.jitter) as f64) as u64;
        let in_order = (delivered_ns + ns(c.delay) + jitter + burst).max(in_order_ns);
        let mut at = in_order;
        if u_reorder < c.reorder {
            at += ns(c.reorder_hold);
            self.counts.reordered += 1;
        }
        if u_corrupt < c.corrupt && !bytes.is_empty() {
            let i = ((u_byte * bytes.len() as f64) as usize).min(bytes.len() - 1);
            // Every byte of a datagram is ASCII, so this one becomes invalid UTF-8: the
            // receiver must see it as malformed (or wrongly signed), never as other values.
            bytes[i] ^= 0xff;
            self.counts.corrupted += 1;
        }
        let mut out = vec![Departure { at_ns: at, bytes }];
        if u_duplicate < c.duplicate {
            out.push(out[0].clone());
            self.counts.duplicated += 1;
        }
        for _ in 0..c.repeat {
            out.push(out[0].clone());
        }
        self.counts.repeated += u64::from(c.repeat);
        if let Some(old) = previous.filter(|_| u_replay < c.replay) {
            out.push(Departure { at_ns: at, bytes: old.to_vec() });
            self.counts.replayed += 1;
        }
        (out, in_order)
    }

    /// True when robot `id` is silent at emulator time `t_ns`.
    pub fn robot_silent(&self, id: u32, t_ns: u64) -> bool {
        id == self.cfg.silent_robot && t_ns >= ns(self.cfg.silent_at)
    }

    /// True when camera `id` is stalled at emulator time `t_ns`.
    pub fn camera_stalled(&self, id: u32, t_ns: u64) -> bool {
        id == self.cfg.stall_camera && (ns(self.cfg.stall_from)..ns(self.cfg.stall_until)).contains(&t_ns)
    }

    /// The stranger's period, ns, if there is one.
    pub fn stranger_period_ns(&self) -> Option<u64> {
        (self.cfg.stranger_period > 0.0).then(|| ns(self.cfg.stranger_period))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn faults(cfg: FaultsConfig) -> Faults {
        Faults::new(&cfg, 3)
    }

    #[test]
    fn without_faults_a_datagram_leaves_once_unchanged_on_delivery() {
        let mut f = faults(FaultsConfig::default());
        let (out, next) = f.shape(1_000, 0, b"{\"v\":1}".to_vec(), Some(b"old"));
        assert_eq!(out, vec![Departure { at_ns: 1_000, bytes: b"{\"v\":1}".to_vec() }]);
        assert_eq!(next, 1_000);
        let (out, next) = f.shape(500, 1_000, b"x".to_vec(), None);
        assert_eq!((out[0].at_ns, next), (1_000, 1_000), "never before the previous datagram");
        assert_eq!(f.counts, FaultCounts::default());
    }

    #[test]
    fn faults_built_by_hand_with_negative_times_shape_without_panicking() {
        let cfg = FaultsConfig {
            delay: -1.0,
            jitter: f64::NAN,
            reorder: 1.0,
            reorder_hold: -0.5,
            ..Default::default()
        };
        let (out, next) = faults(cfg).shape(1_000, 0, b"x".to_vec(), None);
        assert_eq!((out[0].at_ns, next), (1_000, 1_000), "every time counted as 0");
    }

    #[test]
    fn certain_faults_always_happen() {
        let cfg = FaultsConfig {
            delay: 0.002,
            reorder: 1.0,
            reorder_hold: 0.03,
            corrupt: 1.0,
            duplicate: 1.0,
            replay: 1.0,
            ..Default::default()
        };
        let mut f = faults(cfg);
        let sent = b"{\"kind\":\"hello\"}".to_vec();
        let (out, in_order) = f.shape(1_000, 0, sent.clone(), Some(b"old"));
        assert_eq!(in_order, 1_000 + 2_000_000, "the hold does not delay the next datagram");
        // 1 µs + 2 ms delay + 30 ms hold; a copy of the corrupted datagram, then the old one.
        let at = 1_000 + 2_000_000 + 30_000_000;
        assert_eq!(out.len(), 3);
        assert!(out.iter().all(|d| d.at_ns == at));
        assert_eq!(out[0], out[1]);
        let flipped: Vec<usize> = (0..sent.len()).filter(|i| out[0].bytes[*i] != sent[*i]).collect();
        assert_eq!(flipped.len(), 1, "exactly one byte flipped");
        assert_eq!(out[0].bytes[flipped[0]], sent[flipped[0]] ^ 0xff);
        assert!(std::str::from_utf8(&out[0].bytes).is_err(), "never valid text again");
        assert_eq!(out[2].bytes, b"old");
        let want = FaultCounts {
            reordered: 1,
            bursts: 0,
            duplicated: 1,
            corrupted: 1,
            replayed: 1,
            repeated: 0,
            stranger: 0,
        };
        assert_eq!(f.counts, want);
    }

    #[test]
    fn jitter_stays_within_its_bound_and_rates_match() {
        let cfg = FaultsConfig { jitter: 0.005, duplicate: 0.25, ..Default::default() };
        let mut f = faults(cfg);
        let n = 4000;
        let mut doubled = 0;
        let mut latest = 0;
        for _ in 0..n {
            let (out, _) = f.shape(0, 0, b"x".to_vec(), None);
            latest = latest.max(out[0].at_ns);
            doubled += usize::from(out.len() == 2);
        }
        assert!(latest < 5_000_000 && latest > 4_900_000, "{latest}");
        assert!((doubled as f64 / n as f64 - 0.25).abs() < 0.03, "{doubled}");
        // The same seed draws the same faults.
        let mut again = faults(FaultsConfig { jitter: 0.005, duplicate: 0.25, ..Default::default() });
        let mut first = faults(FaultsConfig { jitter: 0.005, duplicate: 0.25, ..Default::default() });
        assert_eq!(first.shape(0, 0, b"x".to_vec(), None), again.shape(0, 0, b"x".to_vec(), None));
    }

    #[test]
    fn a_burst_holds_its_datagram_in_order_and_the_next_queues_behind_it() {
        let mut f = faults(FaultsConfig { burst: 1.0, burst_delay: 0.05, ..Default::default() });
        let (out, in_order) = f.shape(1_000, 0, b"x".to_vec(), None);
        assert_eq!(out[0].at_ns, 1_000 + 50_000_000);
        assert_eq!(in_order, out[0].at_ns, "unlike a reorder, the next datagram cannot overtake it");
        let mut f = faults(FaultsConfig { burst: 0.1, burst_delay: 0.05, ..Default::default() });
        let held = (0..4000).filter(|_| f.shape(0, 0, b"x".to_vec(), None).0[0].at_ns > 0).count();
        assert_eq!(held as u64, f.counts.bursts);
        assert!((held as f64 / 4000.0 - 0.1).abs() < 0.015, "{held}");
    }

    #[test]
    fn repeat_sends_every_datagram_that_many_more_times_at_its_instant() {
        let mut f = faults(FaultsConfig { repeat: 9, ..Default::default() });
        let (out, _) = f.shape(7_000, 0, b"x".to_vec(), None);
        assert_eq!(out, vec![Departure { at_ns: 7_000, bytes: b"x".to_vec() }; 10], "ten in all");
        assert_eq!(f.counts.repeated, 9);
    }

    #[test]
    fn silence_and_stalls_cover_their_intervals() {
        let cfg = FaultsConfig {
            silent_robot: 2,
            silent_at: 1.0,
            stall_camera: 3,
            stall_from: 2.0,
            stall_until: 3.0,
            ..Default::default()
        };
        let f = faults(cfg);
        assert!(!f.robot_silent(2, 999_999_999));
        assert!(f.robot_silent(2, 1_000_000_000) && f.robot_silent(2, u64::MAX));
        assert!(!f.robot_silent(1, 5_000_000_000), "only robot 2");
        assert!(!f.camera_stalled(3, 1_999_999_999));
        assert!(f.camera_stalled(3, 2_000_000_000) && f.camera_stalled(3, 2_999_999_999));
        assert!(!f.camera_stalled(3, 3_000_000_000), "the end is excluded");
        assert!(!f.camera_stalled(1, 2_500_000_000));
    }
}
