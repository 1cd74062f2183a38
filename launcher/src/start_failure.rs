//! A role whose start-up failed on what a restart would read again (its config, its
//! checkpoint, its snapshot, its state file) exits with [`EXIT_START_FAILED`]; the
//! launcher then stops the run at once with the role's message instead of restarting
//! it until its crash limit.

/// The exit code of such a role (sysexits' `EX_CONFIG`).
pub const EXIT_START_FAILED: u8 = 78;

/// Marks an error as a start-up failure that a restart would repeat.
#[derive(Debug)]
pub struct StartFailed(anyhow::Error);

impl std::fmt::Display for StartFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for StartFailed {}

/// `error`, marked as a start-up failure (for `map_err`).
pub fn start_failed(error: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(StartFailed(error.into()))
}

/// The process exit code for `error`: [`EXIT_START_FAILED`] when it is marked, else 1.
pub fn exit_code(error: &anyhow::Error) -> u8 {
    if error.chain().any(|cause| cause.is::<StartFailed>()) {
        EXIT_START_FAILED
    } else {
        1
    }
}
