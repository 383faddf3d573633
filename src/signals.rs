//! SIGTERM and SIGINT: the handler only notes the signal; the step loop reads the note
//! after each step, checkpoints, writes the summary and ends the run ([`crate::driver`]).
//! A second signal while the first is being handled ends the process at once (a user who
//! presses Ctrl-C twice does not want to wait for the checkpoint).

use std::sync::atomic::{AtomicI32, Ordering};

static RECEIVED: AtomicI32 = AtomicI32::new(0);

extern "C" fn note(signal: libc::c_int) {
    if RECEIVED.swap(signal, Ordering::SeqCst) != 0 {
        // async-signal-safe: no unwinding, no allocation
        unsafe { libc::_exit(128 + signal) };
    }
}

/// Installs the handler for SIGTERM and SIGINT (the `eisph run` binary; a library user
/// keeps its own handlers).
pub fn install() {
    let handler = note as extern "C" fn(libc::c_int) as libc::sighandler_t;
    for signal in [libc::SIGTERM, libc::SIGINT] {
        // SAFETY: `note` only touches an atomic and calls `_exit`, both async-signal-safe.
        unsafe { libc::signal(signal, handler) };
    }
}

/// The signal received since the start, if any.
pub fn received() -> Option<i32> {
    match RECEIVED.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// `SIGTERM`, `SIGINT` or the number.
pub fn name(signal: i32) -> String {
    match signal {
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGINT => "SIGINT".into(),
        s => format!("signal {s}"),
    }
}
