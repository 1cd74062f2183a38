//! Typed learner hyperparameters: the `[learner]` table of a training preset
//! (`assets/train/*.toml`), which `unload_launcher::training_config::TrainConfig` reads and validates.

use anyhow::bail;
use serde::{Deserialize, Serialize};
use unload_types::MAX_CHANNELS;

/// Numeric precision of the forward and backward passes. Master weights and the Adam
/// state are always fp32.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Everything in fp32.
    Fp32,
    /// bf16 activations and weight copies (mixed precision), fp32 loss and masters.
    Bf16,
    /// bf16 where the device has fast bf16 arithmetic, else fp32.
    Auto,
}

/// Where the networks live.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// The CPU.
    Cpu,
    /// The first CUDA GPU (needs the `cuda` cargo feature).
    Cuda,
}

/// Shape of the ResNet43-8s critics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkConfig {
    /// Number of critics K: decoders with their own weights over one shared encoder.
    pub critics: usize,
    /// Every channel width is divided by this (1 = the paper; 1, 2, 4, 8 or 16).
    pub width_divisor: usize,
    /// Q maps per critic, one per approach of the run (1 = the paper's front only; at
    /// most [`MAX_CHANNELS`]): action = map * 4096 + pixel.
    #[serde(default = "one_map")]
    pub q_maps: usize,
    /// Whether the network also reads each pixel's height, the frame's fourth channel
    /// (4 input channels); false = the paper's RGB.
    #[serde(default)]
    pub height_input: bool,
}

/// The paper's one Q map.
fn one_map() -> usize {
    1
}

/// Hyperparameters of the learner and of the actors' policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnerConfig {
    /// Transitions per update.
    pub batch_size: usize,
    /// Adam step size.
    pub learning_rate: f64,
    /// Adam first-moment decay.
    pub adam_beta1: f64,
    /// Adam second-moment decay.
    pub adam_beta2: f64,
    /// Adam denominator epsilon.
    pub adam_epsilon: f64,
    /// Discount factor; multiplied by each transition's discount (0 at episode end).
    pub gamma: f32,
    /// Polyak rate of the target network per update.
    pub tau: f64,
    /// Whether the safety bias layer Mask is applied (policy and masked target).
    pub mask: bool,
    /// Bias b that Mask adds to Q inside the workspace.
    pub mask_bias: f32,
    /// With the mask on, the TD target takes the value of the masked greedy action at s'
    /// instead of the raw max over all pixels.
    pub masked_target: bool,
    /// Exploration probability of the uniform branch.
    pub epsilon: f64,
    /// Temperature of the other branch's softmax(Mask(Q) / temperature), > 0: 1 is the
    /// paper's; below 1 the actors play closer to their greedy pick.
    #[serde(default = "unit")]
    pub softmax_temperature: f64,
    /// The observation-only heuristic as a prior, >= 0 (0 = off, the paper): where the
    /// actors and the evaluator choose with the reach check, the k-th action of the
    /// heuristic's ranking gets this / 2^k added to its Q-value (exploring and greedy;
    /// the targets and priorities keep Q). The learned values then override the
    /// heuristic's order only by a margin.
    #[serde(default)]
    pub heuristic_prior: f32,
    /// Steps per return: the actors send n-step transitions (the sum of n discounted
    /// rewards, discount gamma^(n-1), the state n steps on), so the learner's target
    /// r + gamma * discount * V(s') is the n-step target unchanged. 1 = the paper's
    /// one-step target; Ape-X uses 3. The actors cache the Q-values of n + 1 states.
    /// Frames are stored twice per n-step transition (s_t and s_{t+n} are no longer
    /// consecutive), so the replay's memory roughly doubles for n > 1.
    #[serde(default = "one_step")]
    pub n_step: usize,
    /// DrQ's random shift of the sampled images, in pixels along each axis (0 = off, the
    /// paper; at most [`MAX_SHIFT`]): the learner moves s with its action and s' with its
    /// mask, a fresh draw per image and update.
    #[serde(default)]
    pub random_shift: usize,
    /// BBF's periodic resets: every this many updates (0 = never, the paper) the online
    /// critics shrink toward a fresh initialisation (see `reset_keep`) and Adam's state
    /// is cleared; the target critics, which the actors play, follow by their Polyak
    /// steps as before.
    #[serde(default)]
    pub reset_every_updates: u64,
    /// Share of the trained weights a reset keeps: online <- keep x online + (1 - keep)
    /// x fresh, in [0, 1) (shrink and perturb; BBF keeps 0.5 of its encoder).
    #[serde(default = "half")]
    pub reset_keep: f64,
    /// Precision of the passes.
    pub precision: Precision,
    /// Device of the networks.
    pub device: DeviceChoice,
    /// Channels-last memory layout for weights and activations.
    pub channels_last: bool,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Network shape.
    pub network: NetworkConfig,
}

/// Largest `random_shift` (pixels of the 64 x 64 image).
pub const MAX_SHIFT: usize = 16;

fn one_step() -> usize {
    1
}

fn half() -> f64 {
    0.5
}

fn unit() -> f64 {
    1.0
}

impl LearnerConfig {
    /// Checks every value's range; the error names the key and the allowed range.
    pub fn validate(&self) -> anyhow::Result<()> {
        let open01 = |v: f64| v.is_finite() && v > 0.0 && v <= 1.0;
        if self.batch_size == 0 {
            bail!("batch_size must be at least 1");
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            bail!(
                "learning_rate must be a positive number, got {}",
                self.learning_rate
            );
        }
        for (key, value) in [
            ("adam_beta1", self.adam_beta1),
            ("adam_beta2", self.adam_beta2),
        ] {
            if !(value.is_finite() && (0.0..1.0).contains(&value)) {
                bail!("{key} must be in [0, 1), got {value}");
            }
        }
        if !(self.adam_epsilon.is_finite() && self.adam_epsilon > 0.0) {
            bail!("adam_epsilon must be positive, got {}", self.adam_epsilon);
        }
        if !(self.gamma.is_finite() && (0.0..=1.0).contains(&self.gamma)) {
            bail!("gamma must be in [0, 1], got {}", self.gamma);
        }
        if !open01(self.tau) {
            bail!("tau must be in (0, 1], got {}", self.tau);
        }
        if !(self.mask_bias.is_finite() && self.mask_bias >= 0.0) {
            bail!(
                "mask_bias must be a finite number >= 0, got {}",
                self.mask_bias
            );
        }
        if !(self.epsilon.is_finite() && (0.0..=1.0).contains(&self.epsilon)) {
            bail!("epsilon must be in [0, 1], got {}", self.epsilon);
        }
        if !(self.softmax_temperature.is_finite() && self.softmax_temperature > 0.0) {
            bail!(
                "softmax_temperature must be positive (1 = the paper's softmax), got {}",
                self.softmax_temperature
            );
        }
        if !(self.heuristic_prior.is_finite() && self.heuristic_prior >= 0.0) {
            bail!(
                "heuristic_prior must be finite and >= 0 (0 = off), got {}",
                self.heuristic_prior
            );
        }
        if self.random_shift > MAX_SHIFT {
            bail!(
                "random_shift must be in 0..={MAX_SHIFT} pixels, got {}",
                self.random_shift
            );
        }
        if !(self.reset_keep.is_finite() && (0.0..1.0).contains(&self.reset_keep)) {
            bail!("reset_keep must be in [0, 1), got {}", self.reset_keep);
        }
        if !(1..=10).contains(&self.n_step) {
            bail!("n_step must be in 1..=10, got {}", self.n_step);
        }
        self.network.validate()
    }

    /// Whether V(s') is taken at the masked greedy action (`mask` and `masked_target`
    /// both on): the one switch for the learner's TD target and the actors' initial
    /// priority, so the two cannot disagree.
    pub fn uses_masked_target(&self) -> bool {
        self.mask && self.masked_target
    }
}

/// Most critics K: each adds a decoder (the paper uses 2); a bound so that a weights
/// blob or config from elsewhere cannot make the learner build millions of them.
pub const MAX_CRITICS: usize = 16;

impl NetworkConfig {
    /// Channels of the network's input: RGB, and the height where it reads it.
    pub fn input_channels(&self) -> usize {
        if self.height_input { 4 } else { 3 }
    }

    /// Checks K and the width divisor.
    pub fn validate(&self) -> anyhow::Result<()> {
        if !(1..=MAX_CRITICS).contains(&self.critics) {
            bail!(
                "network.critics (K) must be in 1..={MAX_CRITICS}, got {}",
                self.critics
            );
        }
        if !(1..=MAX_CHANNELS).contains(&self.q_maps) {
            bail!(
                "network.q_maps must be in 1..={MAX_CHANNELS} (one per approach), got {}",
                self.q_maps
            );
        }
        if ![1, 2, 4, 8, 16].contains(&self.width_divisor) {
            bail!(
                "network.width_divisor must be 1, 2, 4, 8 or 16, got {}",
                self.width_divisor
            );
        }
        Ok(())
    }
}

impl std::fmt::Display for NetworkConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "K = {}, width divisor {}, {} Q map(s), {} input",
            self.critics,
            self.width_divisor,
            self.q_maps,
            if self.height_input {
                "RGB + height"
            } else {
                "RGB"
            }
        )
    }
}
