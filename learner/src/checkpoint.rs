//! A learner's checkpoint: its critics, Adam moments and counters in the checkpoint
//! format of [`unload_networks::checkpoint`].

use std::path::Path;

use unload_networks::LearnerConfig;
use unload_networks::checkpoint::{self, CheckpointMeta, LearnerState};

use crate::learning::Learner;

impl Learner {
    /// Writes a checkpoint of the whole learner state plus `extra` to `dir`, replacing
    /// an existing one only once the new one is complete and synced
    /// ([`checkpoint::save`]).
    pub fn save_checkpoint(&self, dir: &Path, extra: serde_json::Value) -> anyhow::Result<()> {
        let state = LearnerState {
            config: &self.config,
            updates: self.updates,
            adam_step: self.adam.step,
            parts: [&self.online, &self.target, &self.adam.m, &self.adam.v],
        };
        checkpoint::save(dir, &state, extra, &mut |_| Ok(()))
    }

    /// Restores a learner from `dir` (or its fallback): weights, target, Adam state and
    /// counters exactly as saved, every file checked against its checksum. `config`
    /// must describe the same network (K, width divisor); its other values (device,
    /// precision, hyperparameters) apply from here on.
    pub fn resume(dir: &Path, config: LearnerConfig) -> anyhow::Result<(Self, CheckpointMeta)> {
        let (meta, [online, target, m, v]) = checkpoint::load(dir, config.network)?;
        let learner = Learner::from_parts(
            config,
            &online,
            &target,
            Some((meta.adam_step, m, v)),
            meta.updates,
        )?;
        Ok((learner, meta))
    }
}
