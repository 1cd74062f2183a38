//! The unloading environment: episodes of the paper's rules over the physics scene, the
//! arm's side picks and the camera.

pub(crate) mod faces;
mod frame;
mod reach_check;
mod reachability;
mod seal_aim;
mod surface_normal;
mod types;
mod unload_env;
mod workspace;

pub use faces::{FAILED_RADIUS, face_centre, face_centres};
pub use frame::HEIGHT_STEP_M;
pub use reach_check::{ReachCheck, Reached};
pub use reachability::{Reach, ReachMap};
pub use seal_aim::{AIM_RADIUS, SealAim};
pub use types::{
    Action, EpisodeSummary, NUM_ACTIONS, OBS_SIDE, Observation, StepInfo, StepResult, StepTimings,
};
pub use unload_env::{GENERATOR_ATTEMPTS, MAX_SETTLE_LOSS, UnloadEnv};
pub use workspace::Workspace;
