//! The unit of experience that actors send and the replay stores.

/// Side of the square observation, in pixels.
pub const OBS_SIDE: usize = 64;
/// Bytes per pixel of a stored frame: red, green, blue, then the height of the point the
/// pixel sees (`unload_sim::Observation::frame`). The paper's network reads the first 3.
pub const OBS_CHANNELS: usize = 4;
/// Bytes of one frame, row-major `[row][col][channel]` (HWC), u8.
pub const OBS_BYTES: usize = OBS_SIDE * OBS_SIDE * OBS_CHANNELS;
/// Number of discrete actions: one per pixel, index = `row * 64 + col`.
pub const NUM_ACTIONS: usize = OBS_SIDE * OBS_SIDE;
/// u64 words holding one bit per action (the workspace mask).
pub const MASK_WORDS: usize = NUM_ACTIONS / 64;

/// One bit per pixel: bit `i` is set when pixel `i`'s world point lies in the robot
/// workspace W_I. Word `i / 64`, bit `i % 64`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C)]
pub struct WorkspaceMask(pub [u64; MASK_WORDS]);

impl WorkspaceMask {
    /// Packs one bool per pixel (length [`NUM_ACTIONS`]).
    pub fn from_bools(bits: &[bool]) -> Self {
        assert_eq!(
            bits.len(),
            NUM_ACTIONS,
            "workspace mask needs one bool per pixel"
        );
        let mut words = [0u64; MASK_WORDS];
        for (i, _) in bits.iter().enumerate().filter(|(_, b)| **b) {
            words[i / 64] |= 1 << (i % 64);
        }
        Self(words)
    }

    /// Whether pixel `index` is inside the workspace.
    pub fn contains(&self, index: usize) -> bool {
        mask_bit(&self.0, index)
    }

    /// Number of pixels inside the workspace.
    pub fn count(&self) -> u32 {
        self.0.iter().map(|w| w.count_ones()).sum()
    }
}

/// Bit `index` of mask words laid end to end (one [`WorkspaceMask`], or a batch's
/// `next_mask`: bit `item * NUM_ACTIONS + action`).
pub fn mask_bit(words: &[u64], index: usize) -> bool {
    words[index / 64] >> (index % 64) & 1 == 1
}

/// One transition (s, a, r, gamma, s') with the bookkeeping Ape-X needs.
///
/// `repr(C)` and free of pointers, so it can travel as a zero-copy iceoryx2 payload.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct Transition {
    /// Observation s: the frame (RGB and height), HWC, [`OBS_BYTES`] bytes.
    pub obs: [u8; OBS_BYTES],
    /// Observation s' after the action.
    pub next_obs: [u8; OBS_BYTES],
    /// Workspace mask of s' (used by the target's masked max).
    pub next_mask: WorkspaceMask,
    /// Reward r.
    pub reward: f32,
    /// Discount for bootstrapping from s': 0 at episode end, else 1, or gamma^(n-1)
    /// for an n-step transition (the learner multiplies by its gamma).
    pub discount: f32,
    /// Initial priority computed by the actor (|TD error|); NaN or 0 means "none given"
    /// and the replay uses its current max priority. Negative or infinite is refused.
    pub priority: f32,
    /// The action's flat index, `channel * 4096 + row * 64 + col` (channel 0 only for the
    /// paper's one approach), below `MAX_CHANNELS * 4096`.
    pub action: u16,
    /// Decision step t within the episode.
    pub step: u16,
    /// Which actor produced it.
    pub actor_id: u32,
    /// Episode counter of that actor.
    pub episode_id: u64,
    /// Version of the weights that chose the action.
    pub weight_version: u64,
}

impl Transition {
    /// Checks what the replay and the learner rely on: `action` below
    /// [`MAX_CHANNELS`] * [`NUM_ACTIONS`],
    /// `reward` finite within [`MAX_ABS_REWARD`], `discount` finite in [0, 1],
    /// `priority` NaN or in [0, [`MAX_PRIORITY`]].
    /// The other fields (frames, mask, step, ids, weight version) take any value.
    pub fn check(&self) -> Result<(), TransitionError> {
        check_stored(
            self.actor_id,
            self.episode_id,
            self.step,
            self.action,
            self.reward,
            self.discount,
        )?;
        let p = self.priority;
        if !(p.is_nan() || (0.0..=MAX_PRIORITY).contains(&p)) {
            return Err(TransitionError {
                actor_id: self.actor_id,
                episode_id: self.episode_id,
                step: self.step,
                field: "priority",
                value: p.to_string(),
                expected: "NaN or 0 (none given: the replay uses its max) or a |TD error| > 0 \
                           up to 1e5 (MAX_PRIORITY)",
            });
        }
        Ok(())
    }
}

/// Why a transition was refused: the field, its value, what it must be, and who sent it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(
    "transition from actor {actor_id} (episode {episode_id}, step {step}) has {field} = {value}; it must be {expected}"
)]
pub struct TransitionError {
    /// The sending actor's [`Transition::actor_id`].
    pub actor_id: u32,
    /// Its [`Transition::episode_id`].
    pub episode_id: u64,
    /// Its [`Transition::step`].
    pub step: u16,
    /// The bad field, as named in [`Transition`].
    pub field: &'static str,
    /// The field's value, printed.
    pub value: String,
    /// What the value must be.
    pub expected: &'static str,
}

/// The most action channels (approaches) a run can have: front, top and normal. An
/// action is a flat index channel * [`NUM_ACTIONS`] + pixel below
/// `MAX_CHANNELS * NUM_ACTIONS`.
pub const MAX_CHANNELS: usize = 3;

/// The largest |reward| a transition may carry: well above any reward of the episode
/// rules (R_v = 1 + lambda z_pick is 6 at most with the defaults, R_b is 0 or 1), far
/// below what would overflow a loss (a peer's 3.4e38 made the learner's loss inf).
pub const MAX_ABS_REWARD: f32 = 1e3;
/// The largest initial priority a transition may carry: above the |TD error| any reward
/// within [`MAX_ABS_REWARD`] gives with gamma <= 0.9, so no peer's priority can take
/// over the sampling.
pub const MAX_PRIORITY: f32 = 1e5;

/// The checks of [`Transition::check`] on the fields a stored transition keeps (all
/// but the initial priority), for what a snapshot holds.
pub fn check_stored(
    actor_id: u32,
    episode_id: u64,
    step: u16,
    action: u16,
    reward: f32,
    discount: f32,
) -> Result<(), TransitionError> {
    let bad = |field, value: String, expected| {
        Err(TransitionError {
            actor_id,
            episode_id,
            step,
            field,
            value,
            expected,
        })
    };
    if usize::from(action) >= MAX_CHANNELS * NUM_ACTIONS {
        return bad(
            "action",
            action.to_string(),
            "channel * 4096 + row * 64 + col, below 3 * 4096 (MAX_CHANNELS)",
        );
    }
    if !(reward.is_finite() && reward.abs() <= MAX_ABS_REWARD) {
        return bad(
            "reward",
            reward.to_string(),
            "finite, within +-1000 (MAX_ABS_REWARD)",
        );
    }
    if !(0.0..=1.0).contains(&discount) {
        return bad(
            "discount",
            discount.to_string(),
            "in [0, 1] (0 at episode end, else 1)",
        );
    }
    Ok(())
}
