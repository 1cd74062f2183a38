//! Timing of the learner's hot paths on synthetic data, for `unload bench learner`.

use std::time::Instant;

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unload_types::transition::{MASK_WORDS, NUM_ACTIONS, OBS_BYTES};
use unload_types::{Batch, WorkspaceMask};

use unload_actors::policy::ActorPolicy;
use unload_networks::LearnerConfig;

use crate::learning::Learner;

/// What to time.
#[derive(Clone, Debug)]
pub struct BenchSpec {
    /// Learner and policy settings (batch size, width, precision, device).
    pub config: LearnerConfig,
    /// libtorch intra-op threads.
    pub threads: usize,
    /// Timed updates, after one warm-up update.
    pub updates: usize,
    /// Timed batch-1 actions, after three warm-up actions.
    pub acts: usize,
}

/// Measured times.
#[derive(Clone, Debug)]
pub struct BenchTimings {
    /// Parameters of the network.
    pub params: usize,
    /// Resolved mode, e.g. `bf16-channels-last-cpu`.
    pub mode: String,
    /// Fastest of the timed [`Learner::update`]s on a random batch, milliseconds (the
    /// minimum resists other load on a shared machine).
    pub update_ms: f64,
    /// Mean of the timed updates, milliseconds.
    pub update_mean_ms: f64,
    /// Fastest of the timed [`ActorPolicy::explore`] calls on new images, milliseconds.
    pub act_ms: f64,
    /// Mean of the timed actions, milliseconds.
    pub act_mean_ms: f64,
}

/// Times updates on one random batch and batch-1 exploration actions on distinct
/// random images (so the policy's Q cache never answers).
pub fn measure(spec: &BenchSpec) -> anyhow::Result<BenchTimings> {
    anyhow::ensure!(
        spec.updates > 0 && spec.acts > 0 && spec.threads > 0,
        "updates, acts and threads must be > 0"
    );
    tch::set_num_threads(spec.threads as i32);
    let mut learner = Learner::new(spec.config.clone())?;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let batch = random_batch(spec.config.batch_size, &mut rng);
    learner.update(&batch).context("warm-up update")?;
    let updates = (0..spec.updates)
        .map(|_| timed(|| learner.update(&batch).map(drop)))
        .collect::<anyhow::Result<Vec<_>>>()?;

    let mut policy = ActorPolicy::new(&spec.config, &learner.policy_weights()?)?;
    let mask = WorkspaceMask(std::array::from_fn(|_| rng.random()));
    let images: Vec<Vec<u8>> = (0..spec.acts + 3)
        .map(|_| random_bytes(OBS_BYTES, &mut rng))
        .collect();
    for image in &images[..3] {
        policy.explore(image, &mask, &mut rng);
    }
    let acts = images[3..]
        .iter()
        .map(|image| {
            timed(|| {
                policy.explore(image, &mask, &mut rng);
                Ok(())
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    if let Some(error) = policy.take_error() {
        return Err(error.context("batch-1 action failed"));
    }
    Ok(BenchTimings {
        params: learner.architecture().param_count(),
        mode: learner.runtime().mode(),
        update_ms: min(&updates),
        update_mean_ms: mean(&updates),
        act_ms: min(&acts),
        act_mean_ms: mean(&acts),
    })
}

fn timed(mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let start = Instant::now();
    f()?;
    Ok(start.elapsed().as_secs_f64() * 1e3)
}

fn min(ms: &[f64]) -> f64 {
    ms.iter().copied().fold(f64::INFINITY, f64::min)
}

fn mean(ms: &[f64]) -> f64 {
    ms.iter().sum::<f64>() / ms.len() as f64
}

fn random_bytes(n: usize, rng: &mut ChaCha8Rng) -> Vec<u8> {
    (0..n).map(|_| rng.random()).collect()
}

fn random_batch(n: usize, rng: &mut ChaCha8Rng) -> Batch {
    Batch {
        obs: random_bytes(n * OBS_BYTES, rng),
        next_obs: random_bytes(n * OBS_BYTES, rng),
        next_mask: (0..n * MASK_WORDS).map(|_| rng.random()).collect(),
        actions: (0..n)
            .map(|_| rng.random_range(0..NUM_ACTIONS as u16))
            .collect(),
        rewards: (0..n).map(|_| rng.random()).collect(),
        discounts: vec![1.0; n],
        weights: vec![1.0; n],
        // Sample keys and other replay bookkeeping: unused by the learner.
        ..Default::default()
    }
}
