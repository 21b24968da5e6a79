//! Ctrl-C during `twr run` and `twr demo`: the first stops the session after the update
//! being played (its files written, the folder resumable, exit 130); a second ends twr
//! at once, which also leaves a session `--resume` can finish (every file is written
//! atomically and the run's index lists only complete ones).

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static STOPPED_EARLY: AtomicBool = AtomicBool::new(false);

/// Exit code of a session stopped by Ctrl-C (128 + SIGINT, what shells report).
pub const EXIT_INTERRUPTED: u8 = 130;

#[cfg(unix)]
extern "C" fn on_sigint(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
    // SAFETY: signal() is async-signal-safe; SIG_DFL is a valid disposition. The next
    // Ctrl-C then ends the process as without twr's handler.
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_DFL);
    }
}

/// Catches the first Ctrl-C (sets [`interrupted`]); from now on a session stops at the
/// next update boundary.
pub fn catch() {
    #[cfg(unix)]
    // SAFETY: the handler only stores to an atomic and resets the disposition, both
    // async-signal-safe.
    unsafe {
        libc::signal(
            libc::SIGINT,
            on_sigint as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}

/// Whether Ctrl-C was pressed since [`catch`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// Records that a session stopped early because of Ctrl-C (`main` exits with
/// [`EXIT_INTERRUPTED`]).
pub fn mark_stopped_early() {
    STOPPED_EARLY.store(true, Ordering::SeqCst);
}

/// Whether a session stopped early because of Ctrl-C.
pub fn stopped_early() -> bool {
    STOPPED_EARLY.load(Ordering::SeqCst)
}
