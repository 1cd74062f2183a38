//! The scene census: how the initial scenes of a family come out over many held-out
//! seeds (cartons generated, lost while settling, redrawn scenes).

use crate::env::{MAX_SETTLE_LOSS, UnloadEnv};
use crate::{EnvConfig, SceneFamily, seeds};
use anyhow::Result;
use serde::Serialize;

/// What the initial scenes of one family did over `seeds` held-out seeds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SceneCensus {
    /// The family.
    pub family: SceneFamily,
    /// Held-out seeds 0..seeds of the family.
    pub seeds: usize,
    /// Cartons generated over all kept scenes.
    pub generated: usize,
    /// Cartons that left W_I while the kept scenes settled.
    pub lost: usize,
    /// The largest share one kept scene lost.
    pub worst_share: f32,
    /// The held-out index of that scene.
    pub worst_seed: u64,
    /// Kept scenes that lost more than [`MAX_SETTLE_LOSS`] of their cartons.
    pub over_bar: usize,
    /// Scenes drawn again over all seeds.
    pub retries: usize,
    /// Seeds that needed at least one redraw / seeds.
    pub retry_rate: f32,
    /// The fewest and the most parcels a kept scene started with.
    pub parcels: [usize; 2],
}

/// Resets an environment of `family` on held-out seeds 0..n; `progress` sees each index.
pub fn census(
    config: &EnvConfig,
    family: SceneFamily,
    n: usize,
    mut progress: impl FnMut(usize),
) -> Result<SceneCensus> {
    let mut env = UnloadEnv::new(config.clone().with_scene(family))?;
    let mut c = SceneCensus {
        family,
        seeds: n,
        parcels: [usize::MAX, 0],
        ..SceneCensus::default()
    };
    let mut redrawn = 0;
    for i in 0..n {
        env.reset(seeds::held_out(family, i as u64));
        let s = env.summary();
        c.generated += s.generated;
        c.lost += s.settle_lost;
        let share = s.settle_loss_share();
        if share > c.worst_share {
            (c.worst_share, c.worst_seed) = (share, i as u64);
        }
        c.over_bar += usize::from(share > MAX_SETTLE_LOSS);
        c.retries += s.generator_retries;
        redrawn += usize::from(s.generator_retries > 0);
        c.parcels = [c.parcels[0].min(s.parcels), c.parcels[1].max(s.parcels)];
        progress(i);
    }
    c.retry_rate = redrawn as f32 / n.max(1) as f32;
    if n == 0 {
        c.parcels = [0, 0];
    }
    Ok(c)
}
