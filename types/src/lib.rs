//! What the simulator, the replay and the learner share, and nothing of what they do:
//! the layout of a transition and of a sampled batch, the observation constants, the
//! little-endian readers every decoder of received bytes uses, FNV-1a, the bounded
//! reading of config files, and peer strings fit for a log line.
//!
//! With the `iceoryx2` feature the transition types are zero-copy iceoryx2 payloads.

#![warn(missing_docs)]

pub mod batch;
pub mod config_text;
pub mod fnv1a;
pub mod le_reader;
pub mod shown;
pub mod transition;

pub use batch::{Batch, ReplayProgress, SampleKey};
pub use fnv1a::{Fnv1a, fnv1a};
pub use le_reader::{LeReader, ReadLe};
pub use shown::Shown;
pub use transition::{
    MASK_WORDS, MAX_ABS_REWARD, MAX_CHANNELS, MAX_PRIORITY, NUM_ACTIONS, OBS_BYTES, OBS_CHANNELS,
    OBS_SIDE, Transition, TransitionError, WorkspaceMask, check_stored, mask_bit,
};

#[cfg(feature = "iceoryx2")]
mod zero_copy {
    use iceoryx2::prelude::ZeroCopySend;

    use super::{SampleKey, Transition, WorkspaceMask};

    // SAFETY: plain `repr(C)` data without pointers or references; every bit pattern of
    // the fields is valid.
    unsafe impl ZeroCopySend for Transition {}
    // SAFETY: as above.
    unsafe impl ZeroCopySend for WorkspaceMask {}
    // SAFETY: as above.
    unsafe impl ZeroCopySend for SampleKey {}
}
