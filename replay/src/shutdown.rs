//! [`Shutdown`]: the one "stop now" signal of a process, owned by the binary and
//! handed to every loop that must stop (service loop, actors, learner, blocked sends).
//! SIGTERM/SIGINT set it through a minimal async-signal-safe handler of our own
//! (iceoryx2's handling is switched off on our nodes).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

static SIGNALLED: AtomicBool = AtomicBool::new(false);
static INSTALLED: OnceLock<Result<(), String>> = OnceLock::new();

extern "C" fn on_signal(_signal: libc::c_int) {
    SIGNALLED.store(true, Ordering::SeqCst);
}

/// A cloneable stop request: set by [`Shutdown::request`] or, for one made by
/// [`Shutdown::on_signals`], by SIGTERM/SIGINT.
#[derive(Clone, Debug, Default)]
pub struct Shutdown {
    requested: Arc<AtomicBool>,
    signals: bool,
    /// Set by whoever made this one with [`Shutdown::child`].
    parent: Option<Arc<AtomicBool>>,
}

impl Shutdown {
    /// A stop request that only [`Shutdown::request`] sets.
    pub fn new() -> Self {
        Self::default()
    }

    /// Installs handlers for SIGTERM and SIGINT (once per process); the returned
    /// value is also set by them. A second signal is handled the same way.
    pub fn on_signals() -> anyhow::Result<Self> {
        INSTALLED
            .get_or_init(|| {
                for signal in [libc::SIGTERM, libc::SIGINT] {
                    // SAFETY: a zeroed sigaction with an empty mask and a handler that
                    // only stores to an atomic is a valid, async-signal-safe disposition.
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
        Ok(Self {
            requested: Arc::default(),
            signals: true,
            parent: None,
        })
    }

    /// A stop request that follows this one but can also be requested on its own
    /// (a run stops its threads without stopping its caller).
    pub fn child(&self) -> Self {
        Self {
            requested: Arc::default(),
            signals: self.signals,
            parent: Some(self.requested.clone()),
        }
    }

    /// Asks every holder to stop.
    pub fn request(&self) {
        self.requested.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was requested (or a signal arrived).
    pub fn requested(&self) -> bool {
        self.requested.load(Ordering::Relaxed)
            || self
                .parent
                .as_ref()
                .is_some_and(|p| p.load(Ordering::Relaxed))
            || (self.signals && SIGNALLED.load(Ordering::Relaxed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_follows_its_parent_but_not_the_other_way() {
        let parent = Shutdown::new();
        let child = parent.child();
        child.request();
        assert!(child.requested() && !parent.requested());
        let other = parent.child();
        assert!(!other.requested());
        parent.request();
        assert!(other.requested());
    }
}
