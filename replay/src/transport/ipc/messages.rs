//! What travels on each iceoryx2 service: `repr(C)`, pointer-free, every bit pattern
//! valid. A peer is trusted to be the same build run by the same Unix user (the
//! shared memory's owner); what can be checked (config fingerprint, lengths, values)
//! is checked by the receiver.

use iceoryx2::prelude::ZeroCopySend;

use crate::{OBS_BYTES, SampleKey, WorkspaceMask};

/// What a chunk on `transitions` (data) or `control` (hello, flush) carries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct ChunkHeader {
    /// Random token of the sending sink (one per actor connection).
    pub sender: u64,
    /// Transitions this sender sent before this chunk.
    pub seq: u64,
    /// [`ChunkHeader::DATA`], [`ChunkHeader::HELLO`] or [`ChunkHeader::FLUSH`].
    pub kind: u64,
    /// [`super::config_fingerprint`] of the sender's config.
    pub config: u64,
}

impl ChunkHeader {
    /// The chunk holds transitions.
    pub const DATA: u64 = 0;
    /// A new sender asks for an ack before sending data.
    pub const HELLO: u64 = 1;
    /// The sender asks for an ack of everything it sent.
    pub const FLUSH: u64 = 2;
}

/// The service's answer to a hello or a flush.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Ack {
    /// The sender it answers.
    pub sender: u64,
    /// Transitions received from that sender (counted from its sequence number when
    /// this replay first heard from it).
    pub received: u64,
    /// [`STATUS_OK`] or [`STATUS_CONFIG_MISMATCH`].
    pub status: u64,
    /// The replay's own config fingerprint.
    pub config: u64,
}

/// The request was served.
pub const STATUS_OK: u64 = 0;
/// The peer's config differs from the replay's in something that matters.
pub const STATUS_CONFIG_MISMATCH: u64 = 1;
/// The request asked for more than `service.max_batch`.
pub const STATUS_TOO_LARGE: u64 = 2;

/// A learner's request on `requests`; `batch_size` 0 is a hello (answered at once).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct RequestMsg {
    /// Echoed in the answer's [`BatchHeader`].
    pub id: u64,
    /// Transitions wanted.
    pub batch_size: u64,
    /// [`super::config_fingerprint`] of the learner's config.
    pub config: u64,
}

/// One priority update on `updates`.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PriorityUpdate {
    /// The sampled transition.
    pub key: SampleKey,
    /// Its new priority.
    pub priority: f32,
}

/// Header of an answer on `batches`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct BatchHeader {
    /// The request answered.
    pub request_id: u64,
    /// [`STATUS_OK`], [`STATUS_CONFIG_MISMATCH`] or [`STATUS_TOO_LARGE`].
    pub status: u64,
    /// Random token of the replay process: a new one means the replay restarted.
    pub incarnation: u64,
    /// The replay's own config fingerprint.
    pub config: u64,
    /// Transitions inserted over the replay's lifetime (system env steps).
    pub inserts: u64,
    /// Episode ends inserted over the replay's lifetime.
    pub episodes: u64,
}
/// One sampled transition in shared memory.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct BatchItem {
    /// Observation s.
    pub obs: [u8; OBS_BYTES],
    /// Observation s'.
    pub next_obs: [u8; OBS_BYTES],
    /// Workspace mask of s'.
    pub next_mask: WorkspaceMask,
    /// Key for a priority update.
    pub key: SampleKey,
    /// Importance-sampling weight.
    pub weight: f32,
    /// Reward.
    pub reward: f32,
    /// Discount.
    pub discount: f32,
    /// Action pixel index.
    pub action: u16,
}
