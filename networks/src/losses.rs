//! Critic losses: a [`Loss`] is a value with one home for its TD target, the scalar the
//! learner minimises, and the replay priority of each transition. The learner's update
//! (`unload_learner::Learner`) and the actors' initial priorities
//! (`unload_actors::policy::ActorPolicy::initial_priority`) both go through it, so the
//! two cannot drift. [`of`] is the one place that picks a run's loss.
//!
//! The paper's clipped double-Q loss, [`ClippedDoubleQ`]:
//! - Target: y = r + gamma * discount * V(s'), V(s') = min_k Qbar_k(s', a*), where
//!   a* = argmax_a Mask(min_k Qbar_k(s', a)) when the masked target is on (the action the
//!   masked greedy policy takes at s'; the bias itself is not added to y), and
//!   a* = argmax_a min_k Qbar_k(s', a) (the paper's raw max) otherwise.
//! - Loss: sum over k of the importance-weighted mean squared TD error
//!   mean_i w_i (Q_k(s_i, a_i) - y_i)^2.
//! - New priorities: |y - min_k Q_k(s, a)|, the TD error of the clipped estimate the
//!   policy acts on.

use anyhow::ensure;
use tch::Tensor;
use unload_types::transition::NUM_ACTIONS;

use crate::config::LearnerConfig;

/// A critic loss over fp32 tensors of a batch of B transitions and K critics.
pub trait Loss: Send + Sync + std::fmt::Debug {
    /// TD targets y `[B]` (no gradient) from the target critics' maps at s' (`[B,
    /// 4096]` each), rewards and discounts `[B]` (discount 0: no bootstrap), and, for
    /// the masked target, the additive Mask bias `[B, maps * 4096]` of s' ([`mask_bias`]).
    fn targets(
        &self,
        next_maps: &[Tensor],
        rewards: &Tensor,
        discounts: &Tensor,
        next_bias: Option<&Tensor>,
    ) -> anyhow::Result<Tensor>;

    /// The scalar to minimise, from each critic's Q(s, a) `[B]`, the targets and the
    /// importance weights `[B]`.
    fn loss(&self, q_taken: &[Tensor], y: &Tensor, weights: &Tensor) -> anyhow::Result<Tensor>;

    /// New replay priorities `[B]` (no gradient).
    fn priorities(&self, q_taken: &[Tensor], y: &Tensor) -> anyhow::Result<Tensor>;
}

/// The loss of a run with `config`.
pub fn of(config: &LearnerConfig) -> Box<dyn Loss> {
    Box::new(ClippedDoubleQ {
        gamma: f64::from(config.gamma),
    })
}

/// The paper's clipped double-Q loss (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClippedDoubleQ {
    /// Discount per step.
    pub gamma: f64,
}

impl Loss for ClippedDoubleQ {
    fn targets(
        &self,
        next_maps: &[Tensor],
        rewards: &Tensor,
        discounts: &Tensor,
        next_bias: Option<&Tensor>,
    ) -> anyhow::Result<Tensor> {
        let q = min_over_critics(next_maps)?;
        let value = match next_bias {
            Some(bias) => {
                let best = q.f_add(bias)?.f_argmax(1, true)?;
                q.f_gather(1, &best, false)?.f_squeeze_dim(1)?
            }
            None => q.f_amax([1], false)?,
        };
        Ok((rewards + discounts * value * self.gamma).f_detach()?)
    }

    fn loss(&self, q_taken: &[Tensor], y: &Tensor, weights: &Tensor) -> anyhow::Result<Tensor> {
        ensure!(!q_taken.is_empty(), "need at least one critic");
        let per_critic = q_taken
            .iter()
            .map(|q| {
                Ok((q - y)
                    .f_square()?
                    .f_mul(weights)?
                    .f_mean(tch::Kind::Float)?)
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Tensor::f_stack(&per_critic, 0)?.f_sum(tch::Kind::Float)?)
    }

    fn priorities(&self, q_taken: &[Tensor], y: &Tensor) -> anyhow::Result<Tensor> {
        Ok((y - min_over_critics(q_taken)?).f_abs()?.f_detach()?)
    }
}

/// Elementwise minimum over the K critics' tensors (all of one shape).
pub fn min_over_critics(maps: &[Tensor]) -> anyhow::Result<Tensor> {
    ensure!(!maps.is_empty(), "need at least one critic");
    maps[1..]
        .iter()
        .try_fold(maps[0].shallow_clone(), |acc, m| Ok(acc.f_minimum(m)?))
}

/// Q_k(s, a) `[B]` for each critic, from the online maps `[B, maps * 4096]` and the actions
/// `[B]` (int64).
pub fn taken(maps: &[Tensor], actions: &Tensor) -> anyhow::Result<Vec<Tensor>> {
    let index = actions.f_unsqueeze(1)?;
    maps.iter()
        .map(|m| Ok(m.f_gather(1, &index, false)?.f_squeeze_dim(1)?))
        .collect()
}

/// The additive Mask bias of `n` images over `maps` Q maps each, `n * maps * 4096`
/// values in image-major order: `bias` at the pixels where `inside(i)` (pixel i of all
/// the images' pixels, `image * 4096 + pixel`, lies in W_I), on every map, 0 elsewhere.
/// The acting policy and the masked target both add it.
pub fn mask_bias(n: usize, maps: usize, bias: f32, inside: impl Fn(usize) -> bool) -> Vec<f32> {
    let per_image = maps * NUM_ACTIONS;
    (0..n * per_image)
        .map(|i| {
            let pixel = (i / per_image) * NUM_ACTIONS + i % NUM_ACTIONS;
            if inside(pixel) { bias } else { 0.0 }
        })
        .collect()
}
