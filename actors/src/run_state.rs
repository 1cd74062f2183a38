//! The state of a run that the learner keeps in its checkpoint next to its own:
//! progress counted by the replay, the seed, and the task and schedule it trains on.

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::settings::{AgentConfig, EnvSettings, Schedule};

/// Run state stored in the checkpoint next to the learner's own.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunState {
    /// Environment steps so far.
    pub env_steps: u64,
    /// Actor episodes so far.
    pub episodes: u64,
    /// The run's seed.
    pub seed: u64,
    /// Wall seconds of earlier invocations.
    pub wall_s: f64,
    /// The task settings of the run (eval needs the reward).
    pub env: EnvSettings,
    /// The schedule of the run.
    pub schedule: Schedule,
}

impl RunState {
    /// The state of a run that has not started.
    pub fn fresh(config: AgentConfig<'_>, seed: u64) -> Self {
        Self {
            env_steps: 0,
            episodes: 0,
            seed,
            wall_s: 0.0,
            env: config.env.clone(),
            schedule: config.schedule.clone(),
        }
    }

    /// Reads the run state a checkpoint's metadata holds.
    pub fn from_checkpoint(extra: serde_json::Value, dir: &Path) -> anyhow::Result<Self> {
        serde_json::from_value(extra).with_context(|| {
            format!(
                "{} holds no run state: was it written by `unload train` or `unload learner`?",
                dir.display()
            )
        })
    }
}
