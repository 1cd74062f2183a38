//! A sampled batch, gathered into contiguous arrays for the learner.

use crate::transition::{MASK_WORDS, OBS_BYTES};

/// Identifies a stored transition for a later priority update. `generation` changes
/// whenever the slot is overwritten, so an update for an evicted transition is ignored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(C)]
pub struct SampleKey {
    /// Slot index in the ring buffer.
    pub slot: u32,
    /// Insert counter of the transition that occupied the slot when sampled.
    pub generation: u64,
}

/// How far the whole system has got, as the replay counts it (lifetime counters,
/// kept in snapshots): sent to the learner with every batch, so env steps, episodes
/// and evaluation cadence are system-wide in every deployment.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReplayProgress {
    /// Transitions inserted: environment steps of all actors.
    pub inserts: u64,
    /// Episode ends inserted: episodes of all actors.
    pub episodes: u64,
}

/// `len` transitions laid out field by field (structure of arrays).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Observations s, `len * OBS_BYTES` bytes, HWC per image.
    pub obs: Vec<u8>,
    /// Observations s', same layout.
    pub next_obs: Vec<u8>,
    /// Workspace masks of s', `len * MASK_WORDS` words.
    pub next_mask: Vec<u64>,
    /// Action pixel indices.
    pub actions: Vec<u16>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// Discounts (0 at episode end).
    pub discounts: Vec<f32>,
    /// Importance-sampling weights w_i, max-normalised; all ones under uniform sampling.
    pub weights: Vec<f32>,
    /// Keys of the sampled transitions, for the replay's priority updates.
    pub keys: Vec<SampleKey>,
    /// The system's progress when the batch was drawn.
    pub progress: ReplayProgress,
}

impl Batch {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether the batch holds no transition.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Bytes of one observation in [`Batch::obs`].
    pub const OBS_STRIDE: usize = OBS_BYTES;
    /// Words of one mask in [`Batch::next_mask`].
    pub const MASK_STRIDE: usize = MASK_WORDS;
}
