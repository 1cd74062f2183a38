//! Prometheus metrics of the learner loop.

use std::sync::LazyLock;

use prometheus::{IntCounter, IntGauge};

/// The learner's gauges and counters (one learner per process).
pub struct LearnerMetrics {
    updates: IntCounter,
    loss: prometheus::Gauge,
    mean_q: prometheus::Gauge,
    /// Normalised picks of the last greedy evaluation.
    pub eval_picks: prometheus::Gauge,
    /// Normalised picks outside W_I of the last greedy evaluation.
    pub eval_out_of_workspace: prometheus::Gauge,
    env_steps: IntGauge,
    episodes: IntGauge,
}

static LEARNER: LazyLock<LearnerMetrics> = LazyLock::new(|| LearnerMetrics {
    updates: prometheus::register_int_counter!("learner_updates_total", "Learner updates")
        .expect("metric registers once"),
    loss: prometheus::register_gauge!("learner_loss", "Loss of the last update")
        .expect("metric registers once"),
    mean_q: prometheus::register_gauge!("learner_mean_q", "Mean min_k Q(s, a) of the last batch")
        .expect("metric registers once"),
    eval_picks: prometheus::register_gauge!(
        "learner_eval_picks",
        "Normalised picks of the last evaluation"
    )
    .expect("metric registers once"),
    eval_out_of_workspace: prometheus::register_gauge!(
        "learner_eval_out_of_workspace",
        "Normalised picks outside W_I of the last evaluation"
    )
    .expect("metric registers once"),
    env_steps: prometheus::register_int_gauge!(
        "learner_env_steps",
        "Environment steps of the whole system, as the replay counts them"
    )
    .expect("metric registers once"),
    episodes: prometheus::register_int_gauge!(
        "learner_episodes",
        "Episodes of the whole system, as the replay counts them"
    )
    .expect("metric registers once"),
});

impl LearnerMetrics {
    /// The process's learner metrics.
    pub fn get() -> &'static Self {
        &LEARNER
    }

    /// Records the system's progress.
    pub fn record_progress(&self, env_steps: u64, episodes: u64) {
        self.env_steps.set(env_steps as i64);
        self.episodes.set(episodes as i64);
    }

    /// Records one update.
    pub fn record(&self, stats: &crate::UpdateStats) {
        self.updates.inc();
        self.loss.set(f64::from(stats.loss));
        self.mean_q.set(f64::from(stats.mean_q));
    }
}
