//! Ctrl-C, SIGTERM and SIGHUP. One handler for the whole process: a verb that can end early
//! with a valid output (`record`) asks for a graceful stop and polls [`requested`]; for every
//! other verb the signal removes the unfinished outputs and exits 130 at once.

use std::sync::atomic::{AtomicBool, Ordering};

static GRACEFUL: AtomicBool = AtomicBool::new(false);
static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Installs the handler; call once, before any output file is created.
pub fn install() {
    // If a handler cannot be installed, a signal simply kills the process; a killed
    // recording is still recoverable.
    let _ = ctrlc::set_handler(|| {
        if GRACEFUL.load(Ordering::SeqCst) {
            REQUESTED.store(true, Ordering::SeqCst);
        } else {
            crate::files::abandon_all_and_exit(crate::exit::Code::Interrupted as i32);
        }
    });
    ignore_file_size_signal();
}

/// From now on a signal only sets [`requested`]: the verb stops on its own and finishes
/// its output.
pub fn stop_gracefully() {
    GRACEFUL.store(true, Ordering::SeqCst);
}

/// True once a signal arrived in graceful mode.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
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
