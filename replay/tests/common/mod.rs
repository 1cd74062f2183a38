//! What the replay's tests share.

use std::time::{Duration, Instant};

/// How long a wait may take before the test fails.
pub const TIMEOUT: Duration = Duration::from_secs(10);

/// Polls `done` every millisecond until it holds, or panics with `what` after
/// [`TIMEOUT`].
pub fn wait_until(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + TIMEOUT;
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting until {what}");
        std::thread::sleep(Duration::from_millis(1));
    }
}
