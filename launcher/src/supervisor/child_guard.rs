//! A child process that cannot outlive the scope that started it: killed (SIGKILL) and
//! reaped when dropped, on every way out of a bench or a test (a failed assert included).

use std::ops::{Deref, DerefMut};
use std::process::Child;

/// Owns a child process; use it as the [`Child`] it derefs to.
pub struct ChildGuard(pub Child);

impl Deref for ChildGuard {
    type Target = Child;

    fn deref(&self) -> &Child {
        &self.0
    }
}

impl DerefMut for ChildGuard {
    fn deref_mut(&mut self) -> &mut Child {
        &mut self.0
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}
