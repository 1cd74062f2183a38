//! Typed configuration of the simulator, read from the TOML files in `assets/`.
//!
//! Every config type has a `Default` that parses the asset embedded at build time, a
//! `from_toml_str` and a `load(path)` (from `toml_file::toml_config!`); all three validate the
//! values and say what is wrong.

mod approach;
mod cartons;
mod episode;
mod pick_aim;
mod robot;
mod scene;
mod toml_file;
mod tool;

pub use crate::registry::families::SceneFamily;
pub use approach::{Approach, check_approaches, parse_approaches};
pub use cartons::{CartonConfig, orientations};
pub use episode::{ColumnOrder, EpisodeConfig, RewardKind, ScriptedConfig, WorkspaceConfig};
pub use pick_aim::PickAim;
pub use robot::{
    Axis, BaseConfig, ControllerConfig, IkConfig, JOINTS, JointConfig, PlannerConfig, PostPickPath,
    RobotConfig,
};
pub use scene::{
    FloorConfig, MESSY_LOWEST_TOP, ParcelConfig, PhysicsConfig, SceneConfig, WallConfig, WallRegion,
};
pub use tool::{PadConfig, Seal, ToolConfig};

use crate::camera::CameraConfig;
use anyhow::{Result, bail};
use std::path::Path;

/// Everything an [`crate::UnloadEnv`] is built from; the default is the embedded assets.
#[derive(Debug, Clone, Default)]
pub struct EnvConfig {
    /// Wall, parcels, floor and physics settings.
    pub scene: SceneConfig,
    /// Arm chain, controller, inverse kinematics and pick planner.
    pub robot: RobotConfig,
    /// Horizon, workspace and reward.
    pub episode: EpisodeConfig,
    /// Camera pose and intrinsics.
    pub camera: CameraConfig,
}

impl EnvConfig {
    /// Returns the config with the given reward kind (the R_b / R_v ablation).
    pub fn with_reward(mut self, reward: RewardKind) -> Self {
        self.episode.reward = reward;
        self
    }

    /// Loads `scene.toml`, `robot.toml` and `episode.toml` from `dir`; the camera keeps
    /// its embedded default.
    pub fn load_dir(dir: &Path) -> Result<Self> {
        let config = Self {
            scene: SceneConfig::load(&dir.join("scene.toml"))?,
            robot: RobotConfig::load(&dir.join("robot.toml"))?,
            episode: EpisodeConfig::load(&dir.join("episode.toml"))?,
            camera: CameraConfig::default(),
        };
        config.validate()?;
        Ok(config)
    }

    /// Returns the config with the given approaches (the Q-map's channels, in order).
    pub fn with_approaches(mut self, approaches: Vec<Approach>) -> Self {
        self.episode.approaches = approaches;
        self
    }

    /// Returns the config with the reach check on or off ([`EpisodeConfig::reach_check`]).
    pub fn with_reach_check(mut self, on: bool) -> Self {
        self.episode.reach_check = on;
        self
    }

    /// Returns the config with the given aim ([`EpisodeConfig::aim`]).
    pub fn with_aim(mut self, aim: PickAim) -> Self {
        self.episode.aim = aim;
        self
    }

    /// Returns the config with the failed faces masked or not
    /// ([`EpisodeConfig::mask_failed`]).
    pub fn with_mask_failed(mut self, on: bool) -> Self {
        self.episode.mask_failed = on;
        self
    }

    /// Returns the config with the approaches fitted to the surface or not
    /// ([`EpisodeConfig::fit_approach`]).
    pub fn with_fit_approach(mut self, on: bool) -> Self {
        self.episode.fit_approach = on;
        self
    }

    /// This config with the mask a policy picks in kept to face centres or not
    /// ([`EpisodeConfig::mask_centres`]).
    pub fn with_mask_centres(mut self, on: bool) -> Self {
        self.episode.mask_centres = on;
        self
    }

    /// Returns the config with the given scene family.
    pub fn with_scene(mut self, family: SceneFamily) -> Self {
        self.scene.family = family;
        self
    }

    /// Checks each part.
    pub fn validate(&self) -> Result<()> {
        self.scene.validate()?;
        self.robot.validate()?;
        self.episode.validate()
    }
}

/// Fails unless `value` is finite and strictly positive.
fn positive(name: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value > 0.0) {
        bail!("{name} must be a positive number, got {value}");
    }
    Ok(())
}

/// Fails unless `value` is finite and not negative.
fn non_negative(name: &str, value: f64) -> Result<()> {
    if !(value.is_finite() && value >= 0.0) {
        bail!("{name} must be zero or positive, got {value}");
    }
    Ok(())
}

/// Fails unless every component is finite.
fn finite(name: &str, values: &[f64]) -> Result<()> {
    if values.iter().any(|v| !v.is_finite()) {
        bail!("{name} must hold finite numbers, got {values:?}");
    }
    Ok(())
}
