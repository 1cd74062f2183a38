//! One slot of the replay's ring: what a stored transition holds besides its two
//! frames (kept once in the frame store).

use crate::WorkspaceMask;

/// What one slot of the ring holds besides its two frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Slot {
    pub(crate) obs: u32,
    pub(crate) next_obs: u32,
    pub(crate) generation: u64,
    pub(crate) next_mask: WorkspaceMask,
    pub(crate) reward: f32,
    pub(crate) discount: f32,
    pub(crate) action: u16,
    pub(crate) step: u16,
    pub(crate) actor_id: u32,
    pub(crate) episode_id: u64,
    pub(crate) weight_version: u64,
}
