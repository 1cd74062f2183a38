//! unload-sim: the robotic unloading task as a fast, deterministic simulator.
//!
//! Parcels stand in front of a KUKA KR70 arm with a suction cup: the paper's wall of
//! 7 x 6 cubes, a wall of mixed cartons or a messy heap (the scene family); an RGB-D
//! camera looks at them. Each decision is one pixel of the 64 x 64 observation: the arm runs
//! a side pick at the pixel's world point (inverse kinematics, a PD joint controller,
//! links and parcel colliding in rapier3d), and the episode applies the paper's rules
//! (workspace W_I, removals with time penalty, rewards R_b / R_v; docs/equations.md).
//!
//! Entry point: [`UnloadEnv`] (`reset(seed)`, `step(action)`); policies in [`policy`].

pub mod bench;
pub mod camera;
pub mod census;
pub mod config;
pub mod control;
pub mod env;
pub mod episode_recorder;
pub mod kinematics;
pub mod physics;
pub mod pick_picture;
pub mod planner;
pub mod policy;
pub mod recording;
pub mod registry;
pub mod rollout;
pub mod seeds;

pub use config::{Approach, EnvConfig, PickAim, RewardKind, SceneFamily};
pub use env::{
    Action, EpisodeSummary, NUM_ACTIONS, OBS_SIDE, Observation, StepInfo, StepResult, StepTimings,
    UnloadEnv, Workspace,
};
pub use policy::Policy;
pub use registry::policies::PolicyKind;
