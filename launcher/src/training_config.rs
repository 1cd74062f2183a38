//! Everything one training run needs, in one typed config (a preset file of
//! `assets/train/`), validated before anything starts.

use crate::toml_location;
use std::path::Path;

use anyhow::{Context, ensure};
use serde::{Deserialize, Serialize};
use unload_actors::settings::{
    AgentConfig, EnvSettings, Exploration, Schedule, check_choice_settings,
};
use unload_networks::LearnerConfig;
use unload_replay::ReplayConfig;
use unload_replay::config::merge_toml;

/// The most actors one run may have (each actor process has its own replay publisher).
pub const MAX_ACTORS: u32 = 64;

/// A built-in training config (a file of `assets/train/`).
pub struct Preset {
    /// Its name (`--preset`, `extends = "..."`).
    pub name: &'static str,
    /// One line for the help text.
    pub about: &'static str,
    /// The TOML.
    pub text: &'static str,
}

/// Every built-in preset: the one list that `--preset`, `extends` and their messages
/// read.
pub const PRESETS: [Preset; 5] = [
    Preset {
        name: "paper",
        about: "the paper's hyperparameters",
        text: include_str!("../../assets/train/paper.toml"),
    },
    Preset {
        name: "quick",
        about: "shows learning on a 2-core CPU within 15 minutes",
        text: include_str!("../../assets/train/quick.toml"),
    },
    Preset {
        name: "mixed",
        about: "quick on the mixed walls",
        text: include_str!("../../assets/train/mixed.toml"),
    },
    Preset {
        name: "blend",
        about: "quick on a blend of the scene families",
        text: include_str!("../../assets/train/blend.toml"),
    },
    Preset {
        name: "messy",
        about: "quick on messy heaps, picking front-on, from the top or along the normal",
        text: include_str!("../../assets/train/messy.toml"),
    },
];

/// A training run: learner, replay, environment, schedule and supervision.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Network, loss and optimiser.
    pub learner: LearnerConfig,
    /// Replay capacity, prioritisation and rate limiting: keys of `assets/replay.toml`
    /// under `[replay.*]`, overriding its defaults.
    #[serde(deserialize_with = "replay_overrides")]
    pub replay: ReplayConfig,
    /// The task's reward.
    pub env: EnvSettings,
    /// How long to train and when to evaluate.
    pub schedule: Schedule,
    /// How the multi-process launcher supervises its roles.
    #[serde(default)]
    pub launcher: LauncherConfig,
    /// Remote actors over Zenoh (`unload train --zenoh-listen`, `unload actor
    /// --zenoh-connect`).
    #[serde(default)]
    pub remote: RemoteConfig,
}

/// Largest `remote.chunks_in_flight`.
pub const MAX_CHUNKS_IN_FLIGHT: usize = 64;

/// How remote actors and the head's Zenoh bridge talk.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RemoteConfig {
    /// A remote actor asks the head for newer weights at most every this many env
    /// steps (Ape-X actors pulled every 400 frames); only the newest version travels.
    pub weights_every_steps: u64,
    /// Weights travel as fp32 instead of bf16. bf16 is half the bytes; it moves the
    /// greedy pick (a few pixels) at 3-26 % of the states of trained quick runs, with
    /// the same evaluation score within noise (`unload bench precision`).
    pub weights_fp32: bool,
    /// The head drops a remote actor it has not heard from for this long, seconds;
    /// its id is then free again.
    pub actor_timeout_s: u64,
    /// How long a remote actor waits for the head to answer one request (a chunk the
    /// rate limiter holds back included) before it reconnects, seconds.
    pub request_timeout_s: u64,
    /// Compress transitions with lz4 (see `unload bench transport`).
    pub lz4: bool,
    /// Chunks a remote actor keeps on their way to the head before it waits for the
    /// oldest answer (1: each chunk waits for its answer). More hide the round trip;
    /// a killed actor loses at most this many chunks that were never answered.
    pub chunks_in_flight: usize,
}

impl Default for RemoteConfig {
    fn default() -> Self {
        Self {
            weights_every_steps: 400,
            weights_fp32: false,
            actor_timeout_s: 30,
            request_timeout_s: 60,
            lz4: true,
            chunks_in_flight: 8,
        }
    }
}

/// Supervision of a multi-process run (`unload train --actors N`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LauncherConfig {
    /// Give up (stop everything, exit with an error) after this many crashes of the
    /// roles within `restart_window_s`.
    pub max_restarts: u32,
    /// The window of `max_restarts`, seconds.
    pub restart_window_s: u64,
    /// Seconds between status lines.
    pub status_every_s: u64,
    /// How long a role waits for its peers (the replay, the first weights), including
    /// a restarted replay, seconds.
    pub connect_timeout_s: u64,
}

impl Default for LauncherConfig {
    fn default() -> Self {
        Self {
            max_restarts: 10,
            restart_window_s: 300,
            status_every_s: 5,
            connect_timeout_s: 120,
        }
    }
}

/// The text of a built-in preset.
fn preset_text(name: &str) -> anyhow::Result<&'static str> {
    match PRESETS.iter().find(|p| p.name == name) {
        Some(preset) => Ok(preset.text),
        None => {
            let names: Vec<&str> = PRESETS.iter().map(|p| p.name).collect();
            anyhow::bail!(
                "unknown preset {:?}: use one of {}, or pass --config FILE",
                unload_types::config_text::bounded(name),
                names.join(", ")
            )
        }
    }
}

/// `table` over the preset its `extends` names (recursively), or `table` itself.
fn resolve_extends(mut table: toml::Table, depth: usize) -> anyhow::Result<toml::Table> {
    let Some(base) = table.remove("extends") else {
        return Ok(table);
    };
    anyhow::ensure!(
        depth < 4,
        "presets extend each other more than 4 deep: a cycle?"
    );
    let name = base
        .as_str()
        .context("extends must be the name of a built-in preset, e.g. extends = \"quick\"")?;
    let mut merged = resolve_extends(toml::from_str(preset_text(name)?)?, depth + 1)?;
    merge_toml(&mut merged, table);
    Ok(merged)
}

fn replay_overrides<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<ReplayConfig, D::Error> {
    let overrides = toml::Table::deserialize(deserializer)?;
    ReplayConfig::from_toml_str(&overrides.to_string())
        .map_err(|e| serde::de::Error::custom(format!("{e:#}")))
}

impl TrainConfig {
    /// What acting, evaluating and learning read of this config.
    pub fn agent(&self) -> AgentConfig<'_> {
        AgentConfig {
            learner: &self.learner,
            env: &self.env,
            schedule: &self.schedule,
        }
    }

    /// A built-in preset by name: `paper`, `quick`, `mixed` or `blend`.
    pub fn preset(name: &str) -> anyhow::Result<Self> {
        Self::from_toml(preset_text(name)?).with_context(|| format!("built-in preset {name}"))
    }

    /// Reads and validates a config file.
    pub fn from_path(path: &Path) -> anyhow::Result<Self> {
        let text = unload_types::config_text::read_config_text(path, "config")?;
        Self::from_toml(&text).with_context(|| format!("bad config {}", path.display()))
    }

    /// The config as TOML, complete (every key), for DIR/config.toml.
    pub fn to_toml(&self) -> anyhow::Result<String> {
        Ok(toml::to_string(self)?)
    }

    /// Parses and validates TOML. A file with `extends = "NAME"` takes the built-in
    /// preset NAME and replaces the keys it gives (tables merge key by key).
    /// A key the reader refuses is named with its line in `text`.
    pub fn from_toml(text: &str) -> anyhow::Result<Self> {
        let table = toml::from_str(text).map_err(|e: toml::de::Error| {
            anyhow::anyhow!(unload_types::config_text::bounded(&e.to_string()))
        })?;
        let table = resolve_extends(table, 0)?;
        let config: Self = toml::Value::Table(table).try_into().map_err(|e| {
            let message = unload_types::config_text::bounded(&format!("{e}"));
            match toml_location::locate(text, &message) {
                Some((line, key)) => anyhow::anyhow!(
                    "line {line}, {}: {message}",
                    unload_types::config_text::bounded(&key)
                ),
                None => anyhow::anyhow!(message),
            }
        })?;
        config.validate()?;
        Ok(config)
    }

    /// The learner config actor `id` acts with: the run's, with that actor's epsilon.
    pub fn actor_learner_config(&self, id: u32) -> LearnerConfig {
        let mut config = self.learner.clone();
        let n = self.schedule.actors;
        if self.schedule.exploration == Exploration::Apex && n > 1 {
            config.epsilon = 0.4f64.powf(1.0 + 7.0 * f64::from(id) / f64::from(n - 1));
        }
        config
    }

    /// Checks every value; the error names the field and the allowed range.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.learner.validate()?;
        self.replay.validate()?;
        let s = &self.schedule;
        ensure!(s.env_steps > 0, "schedule.env_steps must be > 0");
        ensure!(
            s.eval_every_episodes > 0,
            "schedule.eval_every_episodes must be > 0"
        );
        ensure!(s.eval_episodes > 0, "schedule.eval_episodes must be > 0");
        ensure!(
            (1..=MAX_ACTORS).contains(&s.actors),
            "schedule.actors must be in 1..={MAX_ACTORS}, got {}",
            s.actors
        );
        ensure!(
            s.publish_every_updates > 0,
            "schedule.publish_every_updates must be > 0"
        );
        ensure!(s.send_batch > 0, "schedule.send_batch must be > 0");
        ensure!(
            s.heuristic_warmup.is_finite() && (0.0..=1.0).contains(&s.heuristic_warmup),
            "schedule.heuristic_warmup must be a probability in [0, 1], got {}",
            s.heuristic_warmup
        );
        ensure!(
            s.heuristic_warmup == 0.0 || s.random_steps > 0,
            "schedule.heuristic_warmup = {} does nothing with schedule.random_steps = 0: \
             give the warm-up steps, or set heuristic_warmup = 0",
            s.heuristic_warmup
        );
        ensure!(
            s.checkpoint_every_updates > 0,
            "schedule.checkpoint_every_updates must be > 0"
        );
        ensure!(
            self.learner.batch_size <= self.replay.service.max_batch,
            "learner.batch_size = {} exceeds replay.service.max_batch = {}: raise max_batch or lower the batch",
            self.learner.batch_size,
            self.replay.service.max_batch
        );
        ensure!(
            (s.actors as usize) <= self.replay.service.max_actors,
            "schedule.actors = {} exceeds replay.service.max_actors = {}",
            s.actors,
            self.replay.service.max_actors
        );
        unload_sim::config::check_approaches("env.approaches", &self.env.approaches)?;
        let env = self.env.env_config();
        env.validate().context("in [env]")?;
        check_choice_settings(&self.learner, &env.episode)?;
        ensure!(
            self.learner.network.q_maps == self.env.approaches.len(),
            "learner.network.q_maps = {} but env.approaches lists {} ({:?}): the network needs \
             one Q map per approach; set q_maps = {}",
            self.learner.network.q_maps,
            self.env.approaches.len(),
            self.env.approaches,
            self.env.approaches.len()
        );
        let samples_per_insert = self.replay.rate_limiter.samples_per_insert;
        let implied = s.updates_per_env_step * self.learner.batch_size as f64;
        ensure!(
            s.updates_per_env_step.is_finite()
                && s.updates_per_env_step > 0.0
                && (samples_per_insert - implied).abs() <= 1e-9 * implied,
            "replay.rate_limiter.samples_per_insert = {samples_per_insert} but \
             schedule.updates_per_env_step = {} x learner.batch_size = {} makes {implied}: set \
             samples_per_insert to {implied}, or updates_per_env_step to {} for {} updates per \
             env step",
            s.updates_per_env_step,
            self.learner.batch_size,
            samples_per_insert / self.learner.batch_size as f64,
            samples_per_insert / self.learner.batch_size as f64,
        );
        let r = &self.remote;
        ensure!(
            r.weights_every_steps > 0 && r.actor_timeout_s > 0 && r.request_timeout_s > 0,
            "remote.weights_every_steps, remote.actor_timeout_s and remote.request_timeout_s must be > 0"
        );
        ensure!(
            (1..=MAX_CHUNKS_IN_FLIGHT).contains(&r.chunks_in_flight),
            "remote.chunks_in_flight = {} must be in 1..={MAX_CHUNKS_IN_FLIGHT}",
            r.chunks_in_flight
        );
        let l = &self.launcher;
        ensure!(
            l.restart_window_s > 0 && l.status_every_s > 0,
            "launcher.restart_window_s and launcher.status_every_s must be > 0"
        );
        ensure!(
            (1..=86_400).contains(&l.connect_timeout_s),
            "launcher.connect_timeout_s must be in 1..=86400, got {}",
            l.connect_timeout_s
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use unload_sim::SceneFamily;

    #[test]
    fn both_presets_parse_and_validate() {
        let paper = TrainConfig::preset("paper").unwrap();
        assert_eq!(
            (
                paper.learner.batch_size,
                paper.replay.replay.capacity,
                paper.schedule.env_steps
            ),
            (64, 100_000, 100_000)
        );
        let l = &paper.learner;
        assert_eq!(
            (l.learning_rate, l.gamma, l.tau, l.mask_bias, l.epsilon),
            (1e-4, 0.99, 0.005, 100.0, 0.1)
        );
        assert_eq!(
            (l.network.critics, l.network.width_divisor),
            (2, 1),
            "the paper's ResNet43-8s with K = 2"
        );
        let quick = TrainConfig::preset("quick").unwrap();
        assert!(quick.learner.network.width_divisor >= 4);
        // The learner crate's test fixture is this preset's learner, made smaller.
        let mut small = quick.learner.clone();
        small.network.width_divisor = 16;
        small.batch_size = 4;
        small.precision = unload_networks::Precision::Fp32;
        let fixture: LearnerConfig =
            toml::from_str(include_str!("../../networks/tests/small_learner.toml")).unwrap();
        assert_eq!(
            fixture, small,
            "networks/tests/small_learner.toml drifted from quick"
        );
        // Keys a preset leaves out keep assets/replay.toml's values.
        let defaults = unload_replay::ReplayConfig::default().service;
        assert_eq!(quick.replay.service.snapshot_period_s, 60);
        assert_eq!(quick.replay.service.max_batch, defaults.max_batch);
        assert_eq!(quick.replay.service.name, defaults.name);
    }

    #[test]
    fn a_q_map_count_that_does_not_match_the_approaches_says_so() {
        let fewer = "extends = \"messy\"\n[env]\napproaches = [\"front\", \"top\"]\n";
        let error = format!("{:#}", TrainConfig::from_toml(fewer).unwrap_err());
        assert!(
            error.contains("q_maps = 3") && error.contains("set q_maps = 2"),
            "{error}"
        );
        let empty = "extends = \"quick\"\n[env]\napproaches = []\n";
        let error = format!("{:#}", TrainConfig::from_toml(empty).unwrap_err());
        assert!(error.contains("env.approaches is empty"), "{error}");
        let unknown = "extends = \"quick\"\n[env]\napproaches = [\"side\"]\n";
        let error = format!("{:#}", TrainConfig::from_toml(unknown).unwrap_err());
        assert!(error.contains("side") && error.contains("front"), "{error}");
    }

    #[test]
    fn every_lever_config_parses_and_changes_the_preset_it_extends() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/train/levers");
        let mut files = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let text = std::fs::read_to_string(&path).unwrap();
            let lever = TrainConfig::from_toml(&text)
                .unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
            let table: toml::Table = toml::from_str(&text).unwrap();
            let base = table["extends"].as_str().expect("a lever extends a preset");
            let preset = TrainConfig::from_toml(preset_text(base).unwrap()).unwrap();
            let (a, b) = (
                toml::to_string(&lever).unwrap(),
                toml::to_string(&preset).unwrap(),
            );
            assert_ne!(a, b, "{} changes nothing", path.display());
            files += 1;
        }
        assert!(
            files >= 3,
            "only {files} lever configs in {}",
            dir.display()
        );
    }

    #[test]
    fn an_aim_without_the_reach_check_says_to_set_both() {
        let text = "extends = \"quick\"\n[env]\naim = \"face_centre\"\n";
        let error = format!("{:#}", TrainConfig::from_toml(text).unwrap_err());
        assert!(
            error.contains("[env]") && error.contains("needs reach_check = true"),
            "{error}"
        );
        let both = "extends = \"quick\"\n[env]\nreach_check = true\naim = \"seal\"\n";
        assert_eq!(
            TrainConfig::from_toml(both).unwrap().env.aim,
            unload_sim::PickAim::Seal
        );
        let earlier = "extends = \"quick\"\n[env]\nreach_check = true\nseal_aim = true\n";
        assert_eq!(
            TrainConfig::from_toml(earlier).unwrap().env.aim,
            unload_sim::PickAim::Seal,
            "the seal_aim of earlier runs reads as the seal aim"
        );
        let unknown = "extends = \"mixed\"\n[env]\naim = \"middle\"\n";
        let error = format!("{:#}", TrainConfig::from_toml(unknown).unwrap_err());
        assert!(error.contains("face_centre"), "{error}");
    }

    #[test]
    fn scene_presets_extend_quick_with_their_scene_the_approaches_the_reach_check_and_what_won() {
        use unload_sim::PickAim;
        let quick = TrainConfig::preset("quick").unwrap();
        // (preset, scene, the face-centre aim and the failed-face mask, the height input)
        for (name, scene, aim_and_mask, height) in [
            ("mixed", SceneFamily::MIXED, true, true),
            ("messy", SceneFamily::MESSY, true, true),
            ("blend", SceneFamily::BLEND, true, true),
        ] {
            let preset = TrainConfig::preset(name).unwrap();
            assert_eq!(preset.env.scene, scene);
            assert_eq!(preset.env.approaches, unload_sim::Approach::ALL.to_vec());
            assert_eq!(preset.learner.network.q_maps, 3);
            assert!(preset.env.reach_check, "{name}");
            assert_eq!(preset.env.mask_failed, aim_and_mask, "{name}");
            let aim = if aim_and_mask {
                PickAim::FaceCentre
            } else {
                PickAim::None
            };
            assert_eq!(preset.env.aim, aim, "{name}");
            assert_eq!(preset.learner.network.height_input, height, "{name}");
            let mut back = preset.clone();
            back.env.scene = quick.env.scene;
            back.env.approaches = quick.env.approaches.clone();
            back.env.reach_check = quick.env.reach_check;
            back.env.aim = quick.env.aim;
            back.env.mask_failed = quick.env.mask_failed;
            back.learner.network.q_maps = quick.learner.network.q_maps;
            back.learner.network.height_input = quick.learner.network.height_input;
            assert_eq!(back.to_toml().unwrap(), quick.to_toml().unwrap(), "{name}");
        }
        assert!(!quick.env.reach_check);
        // A file's own keys win over the preset's, table by table.
        let own = TrainConfig::from_toml(
            "extends = \"quick\"\n[schedule]\nenv_steps = 77\n[env]\nscene = \"messy\"\n",
        )
        .unwrap();
        assert_eq!(
            (own.schedule.env_steps, own.env.scene),
            (77, SceneFamily::MESSY)
        );
        assert_eq!(own.schedule.random_steps, quick.schedule.random_steps);
        for (text, expected) in [
            ("extends = \"fast\"", "unknown preset"),
            ("extends = 3", "extends must be"),
            ("extends = \"quick\"\n[env]\nscene = \"tidy\"", "tidy"),
        ] {
            let error = format!("{:#}", TrainConfig::from_toml(text).unwrap_err());
            assert!(error.contains(expected), "{text}: {error}");
        }
    }

    #[test]
    fn the_resolved_config_round_trips_through_toml() {
        let mut quick = TrainConfig::preset("quick").unwrap();
        quick.schedule.actors = 3;
        quick.replay.service.name = "unload/run-x".into();
        let text = quick.to_toml().unwrap();
        let back = TrainConfig::from_toml(&text).unwrap();
        assert_eq!(back.to_toml().unwrap(), text);
        assert_eq!(back.replay, quick.replay);
        assert_eq!(back.schedule.actors, 3);
    }

    #[test]
    fn the_random_phase_is_split_between_actors() {
        let mut schedule = TrainConfig::preset("quick").unwrap().schedule;
        schedule.random_steps = 301;
        schedule.actors = 3;
        let shares: Vec<u64> = (0..3).map(|id| schedule.random_steps_of(id)).collect();
        assert_eq!(shares, [101, 100, 100]);
        schedule.actors = 1;
        assert_eq!(schedule.random_steps_of(0), 301);
    }

    #[test]
    fn apex_exploration_spreads_epsilon_from_0_4_to_0_4_to_the_8th() {
        let mut config = TrainConfig::preset("quick").unwrap();
        config.schedule.actors = 8;
        let fixed: Vec<f64> = (0..8)
            .map(|i| config.actor_learner_config(i).epsilon)
            .collect();
        assert!(fixed.iter().all(|&e| e == config.learner.epsilon));
        config.schedule.exploration = Exploration::Apex;
        let eps = |i| config.actor_learner_config(i).epsilon;
        assert!((eps(0) - 0.4).abs() < 1e-12 && (eps(7) - 0.4f64.powi(8)).abs() < 1e-12);
        assert!(
            (eps(1) - 0.4f64.powi(2)).abs() < 1e-12,
            "i = 1 of 8: 0.4^(1 + 7/7)"
        );
        config.schedule.actors = 1;
        assert_eq!(
            config.actor_learner_config(0).epsilon,
            config.learner.epsilon
        );
    }

    #[test]
    fn bad_values_and_unknown_keys_are_named() {
        let bad = preset_text("quick")
            .unwrap()
            .replace("actors = 1", "actors = 0");
        let error = format!("{:#}", TrainConfig::from_toml(&bad).unwrap_err());
        assert!(error.contains("schedule.actors"), "{error}");
        let unknown = format!("{}\n[extra]\nfoo = 1\n", preset_text("quick").unwrap());
        let error = format!("{:#}", TrainConfig::from_toml(&unknown).unwrap_err());
        assert!(error.contains("extra"), "{error}");
        let bad_learner = preset_text("quick")
            .unwrap()
            .replace("\ntau = 0.01\n", "\ntau = 1.5\n");
        let error = format!("{:#}", TrainConfig::from_toml(&bad_learner).unwrap_err());
        assert!(error.contains("tau"), "{error}");
        let unknown_learner = preset_text("quick")
            .unwrap()
            .replace("\ntau = 0.01\n", "\ntau = 0.01\ntua = 1\n");
        let error = format!(
            "{:#}",
            TrainConfig::from_toml(&unknown_learner).unwrap_err()
        );
        assert!(error.contains("tua"), "{error}");
        let big_shift = "extends = \"mixed\"\n[learner]\nrandom_shift = 17\n";
        let error = format!("{:#}", TrainConfig::from_toml(big_shift).unwrap_err());
        assert!(error.contains("random_shift must be in 0..=16"), "{error}");
        let keep_all =
            "extends = \"mixed\"\n[learner]\nreset_every_updates = 500\nreset_keep = 1.0\n";
        let error = format!("{:#}", TrainConfig::from_toml(keep_all).unwrap_err());
        assert!(error.contains("reset_keep must be in [0, 1)"), "{error}");
        let frozen = "extends = \"mixed\"\n[learner]\nsoftmax_temperature = 0.0\n";
        let error = format!("{:#}", TrainConfig::from_toml(frozen).unwrap_err());
        assert!(
            error.contains("softmax_temperature must be positive"),
            "{error}"
        );
        let too_much = "extends = \"mixed\"\n[schedule]\nheuristic_warmup = 1.5\n";
        let error = format!("{:#}", TrainConfig::from_toml(too_much).unwrap_err());
        assert!(error.contains("schedule.heuristic_warmup"), "{error}");
        let unfitted = "extends = \"quick\"\n[env]\nfit_approach = true\n";
        let error = format!("{:#}", TrainConfig::from_toml(unfitted).unwrap_err());
        assert!(
            error.contains("fit_approach = true needs reach_check"),
            "{error}"
        );
        let no_warm_up =
            "extends = \"mixed\"\n[schedule]\nheuristic_warmup = 0.5\nrandom_steps = 0\n";
        let error = format!("{:#}", TrainConfig::from_toml(no_warm_up).unwrap_err());
        assert!(error.contains("random_steps = 0"), "{error}");
        let bad_replay = preset_text("quick")
            .unwrap()
            .replace("capacity = 10000", "capacity = -3");
        assert!(TrainConfig::from_toml(&bad_replay).is_err());
        let ratio_drift = preset_text("quick")
            .unwrap()
            .replace("batch_size = 16", "batch_size = 32");
        let error = format!("{:#}", TrainConfig::from_toml(&ratio_drift).unwrap_err());
        assert!(error.contains("samples_per_insert to 32"), "{error}");
        let half_per_step =
            ratio_drift.replace("updates_per_env_step = 1.0", "updates_per_env_step = 0.5");
        assert!(TrainConfig::from_toml(&half_per_step).is_ok());
        let too_big = preset_text("quick")
            .unwrap()
            .replace("batch_size = 16", "batch_size = 300");
        let error = format!("{:#}", TrainConfig::from_toml(&too_big).unwrap_err());
        assert!(error.contains("max_batch"), "{error}");
        let service = "extends = \"quick\"\n\n[learner]\nbatch_size = 16\n\n\
                       [replay.service]\nsnapshot_period_s = \"x\"\n";
        let error = format!("{:#}", TrainConfig::from_toml(service).unwrap_err());
        assert!(
            error.starts_with("line 7, replay.service.snapshot_period_s: "),
            "{error}"
        );
        let typo = "extends = \"quick\"\n[replay.service]\nsnapshot_perod_s = 5\n";
        let error = format!("{:#}", TrainConfig::from_toml(typo).unwrap_err());
        assert!(
            error.starts_with("line 3, replay.service.snapshot_perod_s: "),
            "{error}"
        );
        let infinite = preset_text("quick")
            .unwrap()
            .replace("alpha = 0.6", "alpha = inf");
        let error = format!("{:#}", TrainConfig::from_toml(&infinite).unwrap_err());
        assert!(
            error.contains("finite") && error.contains("got inf"),
            "{error}"
        );
    }
}
