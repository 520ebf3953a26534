//! Signals: SIGTERM and SIGINT ask running stages to checkpoint and stop (and the scheduler
//! to start nothing new); a second one ends the process at once. SIGPIPE gets its default.

use std::sync::atomic::Ordering;

use memjam::pipeline::stage::STOP;

/// Installs the stop handlers (once; later calls do nothing).
pub fn install_stop_handlers() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
            // SAFETY: the handler only swaps an atomic and may call _exit, both
            // async-signal-safe.
            let r = unsafe {
                signal_hook::low_level::register(sig, move || {
                    if STOP.swap(true, Ordering::SeqCst) {
                        // The second signal: the user means it.
                        signal_hook::low_level::exit(1);
                    }
                })
            };
            if let Err(e) = r {
                eprintln!("memjam: warning: cannot handle signal {sig}: {e}");
            }
        }
    });
}

/// Whether a stop was asked for.
pub fn stopped() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Output piped into `head` should end quietly, as other command-line tools do.
pub fn default_sigpipe() {
    // SAFETY: restores SIGPIPE's default disposition, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
