//! The clipped double-Q loss of the paper, as pure functions of fp32 tensors.
//!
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

/// Elementwise minimum over the K critics' tensors (all of one shape).
pub fn min_over_critics(maps: &[Tensor]) -> anyhow::Result<Tensor> {
    ensure!(!maps.is_empty(), "need at least one critic");
    maps[1..]
        .iter()
        .try_fold(maps[0].shallow_clone(), |acc, m| Ok(acc.f_minimum(m)?))
}

/// TD targets y `[B]` from the target critics' maps at s' (`[B, 4096]` each), rewards
/// and discounts `[B]`, and, for the masked target, the additive Mask bias `[B, 4096]`
/// (b inside the workspace of s', 0 outside).
pub fn td_targets(
    next_maps: &[Tensor],
    rewards: &Tensor,
    discounts: &Tensor,
    next_bias: Option<&Tensor>,
    gamma: f64,
) -> anyhow::Result<Tensor> {
    let q = min_over_critics(next_maps)?;
    let value = match next_bias {
        Some(bias) => {
            let best = q.f_add(bias)?.f_argmax(1, true)?;
            q.f_gather(1, &best, false)?.f_squeeze_dim(1)?
        }
        None => q.f_amax([1], false)?,
    };
    Ok((rewards + discounts * value * gamma).f_detach()?)
}

/// Q_k(s, a) `[B]` for each critic, from the online maps `[B, 4096]` and the actions
/// `[B]` (int64).
pub fn taken(maps: &[Tensor], actions: &Tensor) -> anyhow::Result<Vec<Tensor>> {
    let index = actions.f_unsqueeze(1)?;
    maps.iter()
        .map(|m| Ok(m.f_gather(1, &index, false)?.f_squeeze_dim(1)?))
        .collect()
}

/// Sum over k of mean_i w_i (Q_k(s_i, a_i) - y_i)^2 (a scalar).
pub fn critic_loss(q_taken: &[Tensor], y: &Tensor, weights: &Tensor) -> anyhow::Result<Tensor> {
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

/// New replay priorities |y - min_k Q_k(s, a)| `[B]` (detached).
pub fn priorities(q_taken: &[Tensor], y: &Tensor) -> anyhow::Result<Tensor> {
    Ok((y - min_over_critics(q_taken)?).f_abs()?.f_detach()?)
}
