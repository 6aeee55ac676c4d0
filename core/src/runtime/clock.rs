//! The clocks a run can be driven by, behind one [`Clock`] trait: [`VirtualClock`] for
//! simulation and re-execution (time is whatever the event queue says, waiting costs
//! nothing), [`PacedClock`] for `record --realtime` and `play` (run time at R× the wall
//! clock), and [`CentreClock`], the Centre's monotonic clock of a capture and the
//! emulator's. A clock only tells and waits; it never changes what a run computes.
//!
//! This is core's one clock module: the only place in core that reads the wall or the
//! monotonic clock (clippy.toml disallows the reads elsewhere; docs/RULES.md §3).

use super::stop::StopToken;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Longest single sleep of a waiting clock: a stop request is noticed at least this often.
pub const MAX_SLEEP: Duration = Duration::from_millis(50);

/// Run time, ns from the run's origin, and a way to wait for an instant of it.
pub trait Clock: Send + Sync {
    /// Run time now, ns.
    fn now_ns(&self) -> u64;
    /// Returns once run time `t_ns` is due (at once for a time already past), or earlier
    /// when `stop` is requested: true when `t_ns` was reached.
    fn wait_until(&self, t_ns: u64, stop: &StopToken) -> bool;
}

impl<C: Clock + ?Sized> Clock for std::sync::Arc<C> {
    fn now_ns(&self) -> u64 {
        (**self).now_ns()
    }
    fn wait_until(&self, t_ns: u64, stop: &StopToken) -> bool {
        (**self).wait_until(t_ns, stop)
    }
}

/// Simulated time: it reads the last instant waited for, and waiting never blocks, so a
/// run goes as fast as it computes.
#[derive(Debug, Default)]
pub struct VirtualClock {
    now_ns: AtomicU64,
}

impl VirtualClock {
    /// A virtual clock at t = 0.
    pub fn new() -> Self {
        VirtualClock::default()
    }
}

impl Clock for VirtualClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.load(Ordering::Relaxed)
    }
    fn wait_until(&self, t_ns: u64, _stop: &StopToken) -> bool {
        self.now_ns.fetch_max(t_ns, Ordering::Relaxed);
        true
    }
}

/// Run time at `rate`× the wall clock from the moment the clock was made, which is run time
/// `origin_ns` (a replay of a file starts at its first log time).
#[derive(Debug, Clone, Copy)]
pub struct PacedClock {
    start: Instant,
    origin_ns: u64,
    rate: f64,
}

impl PacedClock {
    /// Run time `origin_ns` is due now; later instants at `rate`× real time (`rate` > 0,
    /// checked by the caller against the documented limits).
    #[allow(clippy::disallowed_methods)] // the clock module: RULES §3
    pub fn new(origin_ns: u64, rate: f64) -> Self {
        PacedClock { start: Instant::now(), origin_ns, rate }
    }

    /// How long after the clock was made run time `t_ns` is due (times before the origin
    /// are due at once).
    pub fn due_after(&self, t_ns: u64) -> Duration {
        Duration::from_secs_f64(t_ns.saturating_sub(self.origin_ns) as f64 / 1e9 / self.rate)
    }
}

impl Clock for PacedClock {
    fn now_ns(&self) -> u64 {
        self.origin_ns + (self.start.elapsed().as_secs_f64() * self.rate * 1e9) as u64
    }
    fn wait_until(&self, t_ns: u64, stop: &StopToken) -> bool {
        sleep_until(self.start + self.due_after(t_ns), stop)
    }
}

/// Unix-epoch time now, ns: the one read of the wall clock (a capture's `origin_unix_ns`).
pub fn unix_now_ns() -> u64 {
    #[allow(clippy::disallowed_methods)] // the clock module: RULES §3
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
}

/// The Centre's run clock of a capture (and the emulator's): monotonic ns since the origin.
#[derive(Debug, Clone, Copy)]
pub struct CentreClock {
    origin: Instant,
    origin_unix_ns: u64,
}

impl CentreClock {
    /// A clock whose t = 0 is now.
    #[allow(clippy::disallowed_methods)] // the clock module: RULES §3
    pub fn start() -> Self {
        CentreClock { origin: Instant::now(), origin_unix_ns: unix_now_ns() }
    }

    /// Run time now, ns.
    pub fn now_ns(&self) -> u64 {
        self.origin.elapsed().as_nanos() as u64
    }

    /// The origin as Unix-epoch ns (recorded as `origin_unix_ns`).
    pub fn origin_unix_ns(&self) -> u64 {
        self.origin_unix_ns
    }
}

impl Clock for CentreClock {
    fn now_ns(&self) -> u64 {
        CentreClock::now_ns(self)
    }
    fn wait_until(&self, t_ns: u64, stop: &StopToken) -> bool {
        sleep_until(self.origin + Duration::from_nanos(t_ns), stop)
    }
}

/// Another clock read from a later origin: its t = 0 is moved, once the run begins, to
/// the instant the run starts ([`Rebased::rebase`]), so a capture's run starts at t = 0 as
/// a simulated one does, whatever its handshake took. Times before the new origin read 0.
#[derive(Debug)]
pub struct Rebased<C> {
    inner: C,
    base_ns: AtomicU64,
}

impl<C: Clock> Rebased<C> {
    /// `inner` as it reads (no shift yet).
    pub fn new(inner: C) -> Self {
        Rebased { inner, base_ns: AtomicU64::new(0) }
    }

    /// This clock's `at_ns` becomes its t = 0.
    pub fn rebase(&self, at_ns: u64) {
        self.base_ns.fetch_add(at_ns, Ordering::Relaxed);
    }
}

impl<C: Clock> Clock for Rebased<C> {
    fn now_ns(&self) -> u64 {
        self.inner.now_ns().saturating_sub(self.base_ns.load(Ordering::Relaxed))
    }
    fn wait_until(&self, t_ns: u64, stop: &StopToken) -> bool {
        self.inner.wait_until(t_ns.saturating_add(self.base_ns.load(Ordering::Relaxed)), stop)
    }
}

/// Sleeps until the wall instant `due`, in slices of at most [`MAX_SLEEP`]; false as soon
/// as `stop` is requested. The one waiting loop of every wall-clock [`Clock`].
pub fn sleep_until(due: Instant, stop: &StopToken) -> bool {
    loop {
        if stop.is_requested() {
            return false;
        }
        #[allow(clippy::disallowed_methods)] // the clock module: RULES §3
        let now = Instant::now();
        if now >= due {
            return true;
        }
        std::thread::sleep((due - now).min(MAX_SLEEP));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_virtual_clock_reads_the_latest_instant_waited_for_and_never_goes_back() {
        let c = VirtualClock::new();
        let stop = StopToken::new();
        assert_eq!(c.now_ns(), 0);
        assert!(c.wait_until(30, &stop));
        assert!(c.wait_until(10, &stop));
        assert_eq!(c.now_ns(), 30);
    }

    #[test]
    fn paced_times_are_due_at_the_rate_from_the_origin() {
        let p = PacedClock::new(2_000_000_000, 10.0);
        // 3 s of run time after the origin at 10× real time: 0.3 s of wall time.
        assert_eq!(p.due_after(5_000_000_000), Duration::from_millis(300));
        assert_eq!(p.due_after(2_000_000_000), Duration::ZERO);
        assert_eq!(p.due_after(1_000_000_000), Duration::ZERO);
        let slow = PacedClock::new(0, 0.5);
        assert_eq!(slow.due_after(1_000_000_000), Duration::from_secs(2));
        assert!(p.now_ns() >= 2_000_000_000, "it starts at its origin");
    }

    #[test]
    fn a_stop_ends_a_paced_wait_before_the_time_is_due() {
        // Due in about 10⁶ s: only the stop can end this wait.
        let p = PacedClock::new(0, 1e-3);
        let stop = StopToken::new();
        assert!(p.wait_until(0, &stop));
        stop.request();
        assert!(!p.wait_until(100_000_000_000_000, &stop));
    }

    #[test]
    fn a_rebased_clock_reads_and_waits_from_its_new_origin() {
        let inner = std::sync::Arc::new(VirtualClock::new());
        let stop = StopToken::new();
        let c = Rebased::new(inner.clone());
        assert!(c.wait_until(700, &stop));
        assert_eq!(c.now_ns(), 700);
        c.rebase(700);
        assert_eq!((c.now_ns(), inner.now_ns()), (0, 700));
        // Waiting for its t = 50 waits for the inner clock's 750.
        assert!(c.wait_until(50, &stop));
        assert_eq!((c.now_ns(), inner.now_ns()), (50, 750));
    }
}
