//! How much bf16 changes what an update computes: the TD targets and the replay
//! priorities of real batches, against fp32 on the same weights (`unload bench
//! precision`). bf16 keeps 8 mantissa bits, so a Q value of 40 is rounded to 0.25.

use std::path::Path;

use serde::Serialize;
use unload_replay::PrioritizedReplay;

use unload_learner::Learner;
use unload_networks::{Precision, read_meta};

/// Differences between the bf16 and the fp32 passes over the same batches.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PrecisionEffect {
    /// Batches compared.
    pub batches: usize,
    /// Transitions compared.
    pub transitions: usize,
    /// Mean |y| in fp32: the scale of the targets.
    pub mean_abs_target: f64,
    /// Mean |y_bf16 - y_fp32|.
    pub mean_target_error: f64,
    /// Largest |y_bf16 - y_fp32|.
    pub max_target_error: f64,
    /// Mean fp32 priority |y - min_k Q_k(s, a)|: the scale of the TD errors.
    pub mean_priority: f64,
    /// Mean |priority_bf16 - priority_fp32|.
    pub mean_priority_error: f64,
    /// Of the pairs of transitions in a batch, the fraction that bf16 orders by priority
    /// as fp32 does (1 = prioritized sampling sees the same order).
    pub priority_order_agreement: f64,
}

/// Compares bf16 with fp32 on `batches` batches sampled from `replay`, both passes with
/// the weights and the learner settings (gamma, mask, batch size) of the checkpoint at
/// `checkpoint`.
pub fn measure(
    checkpoint: &Path,
    replay: &mut PrioritizedReplay,
    batches: usize,
) -> anyhow::Result<PrecisionEffect> {
    anyhow::ensure!(batches >= 1, "compare at least one batch");
    let config = read_meta(checkpoint)?.config;
    anyhow::ensure!(
        replay.len() >= config.batch_size,
        "the replay holds {} transitions, fewer than one batch of {}: nothing to compare \
         (use a run that trained past its first updates)",
        replay.len(),
        config.batch_size
    );
    let with = |precision| {
        let mut config = config.clone();
        config.precision = precision;
        Learner::resume(checkpoint, config).map(|(learner, _)| learner)
    };
    let (fp32, bf16) = (with(Precision::Fp32)?, with(Precision::Bf16)?);
    let (mut targets, mut priorities, mut order) = (Errors::default(), Errors::default(), 0.0);
    for _ in 0..batches {
        let batch = replay.sample(config.batch_size).ok_or_else(|| {
            anyhow::anyhow!("the checkpoint's batch size is {}", config.batch_size)
        })?;
        let (y32, p32) = fp32.targets_and_priorities(&batch)?;
        let (y16, p16) = bf16.targets_and_priorities(&batch)?;
        targets.add(&y32, &y16);
        priorities.add(&p32, &p16);
        order += order_agreement(&p32, &p16);
    }
    Ok(PrecisionEffect {
        batches,
        transitions: targets.count,
        mean_abs_target: targets.mean_reference(),
        mean_target_error: targets.mean_error(),
        max_target_error: targets.max_error,
        mean_priority: priorities.mean_reference(),
        mean_priority_error: priorities.mean_error(),
        priority_order_agreement: order / batches as f64,
    })
}

/// Running sums of |reference| and |other - reference|.
#[derive(Default)]
struct Errors {
    count: usize,
    reference: f64,
    error: f64,
    max_error: f64,
}

impl Errors {
    fn add(&mut self, reference: &[f32], other: &[f32]) {
        for (&r, &o) in reference.iter().zip(other) {
            let error = f64::from((o - r).abs());
            self.count += 1;
            self.reference += f64::from(r.abs());
            self.error += error;
            self.max_error = self.max_error.max(error);
        }
    }

    fn mean_reference(&self) -> f64 {
        self.reference / self.count.max(1) as f64
    }

    fn mean_error(&self) -> f64 {
        self.error / self.count.max(1) as f64
    }
}

/// Of the pairs (i, j) that `reference` orders strictly, the fraction `other` orders the
/// same way (1 when there is no such pair).
pub fn order_agreement(reference: &[f32], other: &[f32]) -> f64 {
    let (mut pairs, mut same) = (0usize, 0usize);
    for i in 0..reference.len() {
        for j in i + 1..reference.len() {
            let want = reference[i].total_cmp(&reference[j]);
            if want.is_eq() {
                continue;
            }
            pairs += 1;
            same += usize::from(other[i].total_cmp(&other[j]) == want);
        }
    }
    if pairs == 0 {
        1.0
    } else {
        same as f64 / pairs as f64
    }
}

#[cfg(test)]
mod tests {
    use super::order_agreement;

    #[test]
    fn order_agreement_counts_the_pairs_kept_in_order() {
        assert_eq!(order_agreement(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 1.0);
        assert_eq!(order_agreement(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]), 0.0);
        // (0, 1) and (0, 2) keep their order, (1, 2) ties: 2 of 3.
        assert!((order_agreement(&[1.0, 2.0, 3.0], &[0.0, 2.5, 2.5]) - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(order_agreement(&[1.0, 1.0], &[2.0, 1.0]), 1.0);
    }
}
