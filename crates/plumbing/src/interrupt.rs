//! Ctrl-C (SIGINT) and SIGTERM (what SLURM sends at a job's time limit) as a request to stop:
//! a long command checks [`requested`] at safe points, saves its state and exits, instead of
//! dying mid-way and losing everything since its last checkpoint. A second signal kills as usual.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    // Only an atomic store: async-signal-safe.
    REQUESTED.store(true, Ordering::SeqCst);
}

/// Installs the handlers (once per process, by the binary, before work starts). With
/// `SA_RESETHAND` the handler is used once: a second Ctrl-C ends the process at once.
pub fn install() {
    // SAFETY: `on_signal` only stores to an atomic; the sigaction struct is fully initialised.
    unsafe {
        let mut action: libc::sigaction = std::mem::zeroed();
        action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
        action.sa_flags = libc::SA_RESETHAND | libc::SA_RESTART;
        libc::sigemptyset(&mut action.sa_mask);
        for signal in [libc::SIGINT, libc::SIGTERM] {
            libc::sigaction(signal, &action, std::ptr::null_mut());
        }
    }
}

/// The flag the handlers set (for loops that take it as a parameter).
pub fn flag() -> &'static AtomicBool {
    &REQUESTED
}

/// True once SIGINT or SIGTERM arrived (after [`install`]).
pub fn requested() -> bool {
    REQUESTED.load(Ordering::SeqCst)
}

#[cfg(test)]
mod tests {
    /// A SIGTERM sent to this process sets the flag and does not end the process.
    #[test]
    fn a_signal_is_a_request_not_a_death() {
        super::install();
        // SAFETY: raise delivers the signal to this thread; the handler only stores an atomic.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(super::requested());
    }
}
