//! Prometheus metrics of the actors, labelled by actor id.

use std::sync::LazyLock;

use prometheus::{IntCounter, IntCounterVec, register_int_counter_vec};

use crate::episode_stats::EpisodeStats;

static ENV_STEPS: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!("unload_actor_env_steps_total", "Environment steps (decisions) taken", &["actor"])
        .expect("metric registers once")
});
static EPISODES: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!("unload_actor_episodes_total", "Episodes finished", &["actor"]).expect("metric registers once")
});
static PICKS: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!("unload_actor_picks_total", "Successful picks", &["actor"]).expect("metric registers once")
});
static OUT_OF_WORKSPACE: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!("unload_actor_out_of_workspace_total", "Attempted picks outside W_I", &["actor"])
        .expect("metric registers once")
});

/// One actor's handles into the shared metric families.
pub struct ActorMetrics {
    /// Environment steps of this actor.
    pub env_steps: IntCounter,
    episodes: IntCounter,
    picks: IntCounter,
    out_of_workspace: IntCounter,
}

impl ActorMetrics {
    /// The counters labelled with `actor`.
    pub fn for_actor(actor: u32) -> Self {
        let label = actor.to_string();
        Self {
            env_steps: ENV_STEPS.with_label_values(&[&label]),
            episodes: EPISODES.with_label_values(&[&label]),
            picks: PICKS.with_label_values(&[&label]),
            out_of_workspace: OUT_OF_WORKSPACE.with_label_values(&[&label]),
        }
    }

    /// Counts a finished episode.
    pub fn record_episode(&self, stats: &EpisodeStats) {
        self.episodes.inc();
        self.picks.inc_by(u64::from(stats.picks));
        self.out_of_workspace.inc_by(u64::from(stats.out_of_workspace));
    }
}
