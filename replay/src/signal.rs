//! SIGTERM/SIGINT handling of our own: a flag that the service loop polls, set by a
//! minimal async-signal-safe handler (iceoryx2's handling is switched off on our nodes).

use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

static TERMINATE: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<Result<(), String>> = OnceLock::new();

extern "C" fn on_signal(_signal: libc::c_int) {
    TERMINATE.store(true, Ordering::SeqCst);
}

/// Whether SIGTERM/SIGINT arrived (after [`termination_flag`] installed the handlers).
pub fn termination_requested() -> bool {
    TERMINATE.load(Ordering::SeqCst)
}

/// Installs handlers for SIGTERM and SIGINT (once per process) and returns the flag
/// they set. A second signal is handled the same way (no forced exit).
pub fn termination_flag() -> anyhow::Result<&'static AtomicBool> {
    INSTALLED
        .get_or_init(|| {
            for signal in [libc::SIGTERM, libc::SIGINT] {
                // SAFETY: a zeroed sigaction with an empty mask and a handler that only
                // stores to an atomic is a valid, async-signal-safe disposition.
                let rc = unsafe {
                    let mut action: libc::sigaction = std::mem::zeroed();
                    action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
                    action.sa_flags = libc::SA_RESTART;
                    libc::sigemptyset(&mut action.sa_mask);
                    libc::sigaction(signal, &action, std::ptr::null_mut())
                };
                if rc != 0 {
                    return Err(format!(
                        "sigaction({signal}) failed: {}",
                        std::io::Error::last_os_error()
                    ));
                }
            }
            Ok(())
        })
        .clone()
        .map_err(|e| anyhow::anyhow!(e))?;
    Ok(&TERMINATE)
}
