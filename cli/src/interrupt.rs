//! Ctrl-C, SIGTERM and SIGHUP. One handler for the whole process: a verb that can end early
//! with a valid output (`record`, `capture`, `emulate`) asks for a graceful stop and hands
//! [`stop_token`] to the run; for every other verb the signal removes the unfinished outputs
//! and exits 130 at once.

use formlog_core::runtime::StopToken;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::LazyLock;

static GRACEFUL: AtomicBool = AtomicBool::new(false);
/// The process's one stop token: set by a signal in graceful mode.
static STOP: LazyLock<StopToken> = LazyLock::new(StopToken::new);

/// Installs the handler; call once, before any output file is created.
pub(crate) fn install() {
    // If a handler cannot be installed, a signal simply kills the process; a killed
    // recording is still recoverable.
    let _ = ctrlc::set_handler(|| {
        if GRACEFUL.load(Ordering::SeqCst) {
            STOP.request();
        } else {
            crate::files::abandon_all_and_exit(crate::exit::Code::Interrupted as i32);
        }
    });
    ignore_file_size_signal();
}

/// From now on a signal only sets the [`stop_token`]: the verb stops on its own and
/// finishes its output.
pub(crate) fn stop_gracefully() {
    GRACEFUL.store(true, Ordering::SeqCst);
}

/// The token a signal sets in graceful mode, to hand to a run's runtime.
pub(crate) fn stop_token() -> StopToken {
    STOP.clone()
}

/// Over a file-size limit (`ulimit -f`), a write then fails with EFBIG, which names the
/// output, instead of SIGXFSZ killing the process with its partial file left behind.
fn ignore_file_size_signal() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to SIG_IGN has no preconditions.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}
