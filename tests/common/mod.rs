//! What the process tests share.

use unload_actors::training_config::TrainConfig;

/// The quick preset shrunk so a whole multi-process run takes seconds: width / 8,
/// batch 8 (one batch per env step), a small replay warm-up and random phase, short
/// evaluations.
pub fn small_quick() -> TrainConfig {
    let mut config = TrainConfig::preset("quick").unwrap();
    config.learner.network.width_divisor = 8;
    config.learner.batch_size = 8;
    let limiter = &mut config.replay.rate_limiter;
    limiter.samples_per_insert = 8.0;
    limiter.tolerance = 400.0;
    limiter.min_size = 40;
    config.schedule.random_steps = 40;
    config.schedule.eval_every_episodes = 2;
    config.schedule.eval_episodes = 1;
    config.validate().unwrap();
    config
}

/// [`small_quick`] with `change` applied, as TOML.
pub fn small_quick_config(change: impl FnOnce(&mut TrainConfig)) -> String {
    let mut config = small_quick();
    change(&mut config);
    config.validate().unwrap();
    config.to_toml().unwrap()
}
