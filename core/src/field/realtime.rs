//! Real-time scheduling for a capture's control loop (and its recorder thread, which
//! shares the allocator's locks with it). On a shared machine an ordinary
//! thread can wait several milliseconds for a core (a compiler, a browser, the emulator),
//! which is a late tick; under `SCHED_FIFO` the loop preempts them all as soon as its
//! `ppoll` returns (docs/BENCHMARKS.md has the figures). The kernel's real-time throttling
//! (by default 5 % of every second left to ordinary threads) keeps a flooded loop from
//! starving the machine.

/// The priority a capture asks for by default: above ordinary threads and low among
/// real-time ones, so the kernel's own real-time threads still come first.
pub const DEFAULT_PRIORITY: u8 = 10;
/// The highest `SCHED_FIFO` priority Linux has.
pub const MAX_PRIORITY: u8 = 99;

/// How the calling thread is scheduled after [`raise`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Scheduling {
    /// `SCHED_FIFO` at this priority.
    Fifo(u8),
    /// The ordinary scheduler: not asked for (priority 0), or refused for this reason.
    Normal(Option<String>),
}

impl Scheduling {
    /// How `formlog.end` names it: `"fifo 10"` or `"normal"`.
    pub fn name(&self) -> String {
        match self {
            Scheduling::Fifo(p) => format!("fifo {p}"),
            Scheduling::Normal(_) => "normal".into(),
        }
    }
}

/// Puts the calling thread (only it: threads it starts later inherit the policy, those
/// running already keep theirs) under `SCHED_FIFO` at `priority` (1..=99); 0 asks for
/// nothing. Without the permission (root, `CAP_SYS_NICE` or an `rtprio` limit) the thread
/// stays as it was and the reason is returned.
pub fn raise(priority: u8) -> Scheduling {
    if priority == 0 {
        return Scheduling::Normal(None);
    }
    let param = libc::sched_param { sched_priority: i32::from(priority.min(MAX_PRIORITY)) };
    // SAFETY: sched_setscheduler reads `param` and changes only the calling thread (pid 0).
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 {
        Scheduling::Fifo(priority.min(MAX_PRIORITY))
    } else {
        Scheduling::Normal(Some(std::io::Error::last_os_error().to_string()))
    }
}

/// The priority of the thread a loop at `priority` starts to work for it (the recorder):
/// one below, so it is ahead of every ordinary thread but never in the loop's way when the
/// two share a core (equal `SCHED_FIFO` priorities do not preempt each other). Below 2
/// there is no step down: 0, the ordinary scheduler.
pub fn helper_priority(priority: u8) -> u8 {
    priority.saturating_sub(1)
}

/// Keeps every page of the process in memory, now and later (`mlockall`), and stops the
/// allocator from handing memory back to the kernel (`mallopt`), so the loop takes no
/// page fault once warm: the usual real-time Linux recipe. Only where locking cannot run
/// into a limit (root, or an unlimited `RLIMIT_MEMLOCK`): past a finite limit a later
/// allocation would fail and end the capture. Otherwise, or when refused: the reason, and
/// nothing changed.
pub fn lock_memory() -> Result<(), String> {
    if !memlock_unbounded() {
        return Err("RLIMIT_MEMLOCK is finite, and a capture past it could not allocate".into());
    }
    // SAFETY: mlockall only changes the process's paging, mallopt only glibc's allocator
    // parameters. Neither touches memory Rust owns.
    unsafe {
        if libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            return Err(std::io::Error::last_os_error().to_string());
        }
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_MMAP_MAX, 0);
    }
    Ok(())
}

/// Root (whose `CAP_IPC_LOCK` ignores the limit) or an unlimited `RLIMIT_MEMLOCK`.
fn memlock_unbounded() -> bool {
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: geteuid has no preconditions; getrlimit writes only `limit`.
    unsafe {
        libc::geteuid() == 0
            || (libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) == 0
                && limit.rlim_cur == libc::RLIM_INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The calling thread's current policy and priority, as the kernel reports them.
    fn current() -> (i32, i32) {
        // SAFETY: both calls only read the calling thread's scheduling attributes into `param`.
        unsafe {
            let mut param = libc::sched_param { sched_priority: 0 };
            libc::sched_getparam(0, &mut param);
            (libc::sched_getscheduler(0), param.sched_priority)
        }
    }

    #[test]
    fn a_helper_thread_runs_one_step_below_the_loop_or_ordinarily() {
        assert_eq!([0, 1, 2, 10, 99].map(helper_priority), [0, 0, 1, 9, 98]);
    }

    #[test]
    fn raising_changes_only_the_calling_thread_or_says_why_not() {
        // On a thread of its own, so the test runner's threads keep their scheduling.
        std::thread::spawn(|| {
            assert_eq!(raise(0), Scheduling::Normal(None));
            assert_eq!(current(), (libc::SCHED_OTHER, 0), "priority 0 asks for nothing");
            match raise(12) {
                Scheduling::Fifo(p) => {
                    assert_eq!(p, 12);
                    assert_eq!(current(), (libc::SCHED_FIFO, 12), "the kernel agrees");
                    let child = std::thread::spawn(current).join().unwrap();
                    assert_eq!(child, (libc::SCHED_FIFO, 12), "threads started later inherit it");
                }
                Scheduling::Normal(why) => {
                    assert!(why.is_some_and(|w| !w.is_empty()), "a refusal says why");
                    assert_eq!(current(), (libc::SCHED_OTHER, 0), "a refusal changes nothing");
                }
            }
        })
        .join()
        .unwrap();
        assert_eq!(current().0, libc::SCHED_OTHER, "the test's own thread is untouched");
    }
}
