//! SIGINT and SIGTERM ask a run to stop: the replicas pause at their next
//! observation, the checkpoint is written, and flicker exits with 128 + the
//! signal number, printing how to resume. A second signal of the same kind
//! exits at once (the result path is still never left half-written).

use crate::error::{Error, Result};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// What a second SIGINT or SIGTERM prints before it exits at once.
const SECOND_SIGNAL: &str = "\nflicker: second signal: quit at once without a new checkpoint (the last one written, if any, is kept; no result file)\n";

/// The signal that asked the run to stop (0: none yet).
#[derive(Clone)]
pub struct Stop {
    which: Arc<AtomicUsize>,
}

impl Stop {
    /// Install the handlers for SIGINT and SIGTERM.
    pub fn install() -> Result<Self> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let which = Arc::new(AtomicUsize::new(0));
        let again = Arc::new(AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            let fail =
                |e: std::io::Error| Error::runtime(format!("cannot handle signal {sig}: {e}"));
            // Order matters: the shutdown runs first and fires only on a repeat.
            let repeat = again.clone();
            let action = move || {
                if repeat.load(Ordering::SeqCst) {
                    crate::io::unlink_partial();
                    let msg = SECOND_SIGNAL.as_bytes();
                    // Only async-signal-safe calls here: unlink(2), write(2) and _exit.
                    // SAFETY: a valid buffer of msg.len() bytes, written to stderr.
                    let _ = unsafe { libc::write(2, msg.as_ptr().cast(), msg.len()) };
                    signal_hook::low_level::exit(128 + sig);
                }
            };
            // SAFETY: the action only loads atomics, unlinks, writes and exits.
            unsafe { signal_hook::low_level::register(sig, action) }.map_err(fail)?;
            signal_hook::flag::register(sig, again.clone()).map_err(fail)?;
            signal_hook::flag::register_usize(sig, which.clone(), sig as usize).map_err(fail)?;
        }
        Ok(Stop { which })
    }

    /// A stop nobody can trigger (library use, tests).
    pub fn never() -> Self {
        Stop {
            which: Arc::new(AtomicUsize::new(0)),
        }
    }

    /// Ask to stop as if `sig` had arrived (tests).
    pub fn trigger(&self, sig: i32) {
        self.which.store(sig as usize, Ordering::Relaxed);
    }

    /// The signal received, if any.
    pub fn requested(&self) -> Option<i32> {
        match self.which.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}

/// "SIGINT", "SIGTERM" or the number.
pub fn name(sig: i32) -> String {
    match sig {
        signal_hook::consts::SIGINT => "SIGINT".into(),
        signal_hook::consts::SIGTERM => "SIGTERM".into(),
        s => format!("signal {s}"),
    }
}
