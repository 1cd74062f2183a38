//! The data the environment hands out: observations, actions, step results, summaries.

use crate::camera::Frame;
use crate::config::{Approach, SceneFamily};
use serde::Serialize;
use std::collections::BTreeMap;
use std::time::Duration;

// The observation's side and the action count: one definition for the simulator, the
// replay and the learner.
pub use unload_types::{NUM_ACTIONS, OBS_SIDE};

/// What the agent sees before a decision. Pixel index = v * 64 + u (u = column, v = row,
/// row 0 at the top).
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    /// 8-bit RGB, 64 x 64 x 3, row-major, channel last.
    pub rgb: Vec<u8>,
    /// World point (x, y, z) of each pixel, 64 x 64 x 3; NaN where the pixel sees nothing.
    pub xyz: Vec<f32>,
    /// Whether each pixel's point lies in the workspace W_I (a safe pick), 64 x 64.
    pub workspace_mask: Vec<bool>,
    /// Parcel id seen by each pixel; -1 = floor, -2 = nothing; 64 x 64.
    pub segmentation: Vec<i32>,
}

impl Observation {
    /// Builds the observation of a rendered 64 x 64 frame.
    pub(crate) fn from_frame(frame: &Frame, inside: impl Fn([f32; 3]) -> bool) -> Self {
        Self {
            rgb: frame.rgb.clone(),
            xyz: frame.xyz.iter().flatten().copied().collect(),
            workspace_mask: frame.xyz.iter().map(|&p| inside(p)).collect(),
            segmentation: frame.segmentation.clone(),
        }
    }

    /// The pick point p(a) of a pixel: the world point it sees.
    pub fn point(&self, action: Action) -> [f32; 3] {
        let i = 3 * action.index();
        [self.xyz[i], self.xyz[i + 1], self.xyz[i + 2]]
    }
}

/// A decision: the approach (its channel) and the pixel (u = column, v = row) to pick at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub struct Action {
    /// The approach's channel: an index into the episode's `approaches` (0 = the first,
    /// the only one of the paper's `["front"]`).
    pub channel: u8,
    /// Column, 0..64.
    pub u: u8,
    /// Row, 0..64 (0 at the top).
    pub v: u8,
}

impl Action {
    /// The action of pixel index `index` = v * 64 + u on channel 0. Indices of 4096 and
    /// above give a row beyond 63, which [`crate::UnloadEnv::step`] rejects.
    pub fn from_index(index: usize) -> Self {
        Self::at(0, index)
    }

    /// The action of pixel index `pixel` on channel `channel`.
    pub fn at(channel: usize, pixel: usize) -> Self {
        Self {
            channel: channel.min(usize::from(u8::MAX)) as u8,
            u: (pixel % OBS_SIDE) as u8,
            v: (pixel / OBS_SIDE).min(usize::from(u8::MAX)) as u8,
        }
    }

    /// The action of a flat index over the channels, channel * 4096 + v * 64 + u (a
    /// Q-map's index).
    pub fn from_flat(flat: usize) -> Self {
        Self::at(flat / NUM_ACTIONS, flat % NUM_ACTIONS)
    }

    /// The pixel index v * 64 + u.
    pub fn index(self) -> usize {
        usize::from(self.v) * OBS_SIDE + usize::from(self.u)
    }

    /// The flat index over the channels, channel * 4096 + v * 64 + u.
    pub fn flat(self) -> usize {
        usize::from(self.channel) * NUM_ACTIONS + self.index()
    }

    /// Whether the pixel lies in the 64 x 64 image (the channel is the episode's to check).
    pub fn is_valid(self) -> bool {
        usize::from(self.u) < OBS_SIDE && usize::from(self.v) < OBS_SIDE
    }
}

/// What happened in one step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepInfo {
    /// Time step t at which the decision was taken (0-based).
    pub t: usize,
    /// The chosen pixel and channel.
    pub action: Action,
    /// The approach of the action's channel.
    pub approach: Approach,
    /// p(a): the world point of the pixel (NaN where it sees nothing).
    pub pick_point: [f32; 3],
    /// Whether p(a) lies in W_I (otherwise the arm did not move).
    pub in_workspace: bool,
    /// Whether a parcel was picked and placed.
    pub success: bool,
    /// The reward of this step.
    pub reward: f32,
    /// Parcels that left the scene this step; t advanced by this much.
    pub removed: usize,
    /// Parcels still in the scene.
    pub remaining: usize,
    /// Parcels other than the picked one whose centre moved more than the disturbance
    /// distance during the step.
    pub disturbed: usize,
    /// Parcels removed because their box lay entirely outside W_I after settling.
    pub fallen_out: usize,
    /// Why the pick failed (when it was tried and failed).
    pub failure: Option<String>,
    /// Whether the cup took hold of a parcel other than the one under p(a).
    pub grasped_other: bool,
    /// Parcels that the arm's links (not the cup) touched during the pick.
    pub arm_contacts: usize,
    /// How far the arm's links reached below the floor during the pick (m; 0 = never).
    pub arm_below_floor: f32,
    /// Simulated seconds the decision took: the arm's motion, then the scene settling.
    pub sim_seconds: f32,
}

/// The result of [`crate::UnloadEnv::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepResult {
    /// The observation after the step.
    pub observation: Observation,
    /// The reward of the step.
    pub reward: f32,
    /// Whether the episode ended (no parcel left).
    pub done: bool,
    /// Details of the step.
    pub info: StepInfo,
}

/// Metrics of one episode so far.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct EpisodeSummary {
    /// The seed the episode was reset with.
    pub seed: u64,
    /// The scene family the episode's scene was generated as.
    pub family: SceneFamily,
    /// Parcels in the initial scene: the horizon T and the denominator of the rates.
    pub parcels: usize,
    /// Cartons the generator placed, before the scene settled.
    pub generated: usize,
    /// Cartons that left W_I while the initial scene settled.
    pub settle_lost: usize,
    /// Scenes drawn again because the one before lost too many cartons while settling.
    pub generator_retries: usize,
    /// Successful picks.
    pub picks: usize,
    /// Decisions whose pick point lay outside W_I.
    pub out_of_workspace: usize,
    /// Parcels removed for leaving W_I.
    pub fallen: usize,
    /// Sum of the per-step disturbed counts.
    pub disturbed: usize,
    /// Picks whose cup took hold of a parcel other than the one under p(a).
    pub grasped_other: usize,
    /// Sum of the per-step arm-parcel contacts (parcels touched by the links).
    pub arm_contacts: usize,
    /// The deepest the arm's links reached below the floor in the episode (m).
    pub arm_below_floor: f32,
    /// Failed picks inside W_I by reason ([`crate::planner::PickFailure::kind`]).
    pub failures: BTreeMap<String, usize>,
    /// Decisions taken.
    pub steps: usize,
    /// Simulated seconds of the decisions (arm motion and settling).
    pub sim_seconds: f32,
    /// Sum of the rewards.
    #[serde(rename = "return")]
    pub episode_return: f32,
    /// Successful picks / parcels in the initial scene (the paper's metric).
    pub pick_rate: f32,
    /// Decisions outside W_I / parcels in the initial scene (the paper's metric).
    pub out_of_workspace_rate: f32,
}

impl EpisodeSummary {
    /// The share of the generated cartons that left W_I while the scene settled.
    pub fn settle_loss_share(&self) -> f32 {
        settle_loss_share(self.settle_lost, self.generated)
    }

    /// The failed picks of `summaries` by reason, summed.
    pub fn failures_of(summaries: &[Self]) -> BTreeMap<String, usize> {
        let mut failures = BTreeMap::new();
        for (kind, n) in summaries.iter().flat_map(|s| &s.failures) {
            *failures.entry(kind.clone()).or_default() += n;
        }
        failures
    }
}

/// Wall-clock time spent per part of the simulator (profiling only; never affects results).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimings {
    /// Decisions timed.
    pub decisions: usize,
    /// Arm motion and physics (controller, collision queries, rigid-body steps).
    pub physics: Duration,
    /// Camera rendering of the observations.
    pub render: Duration,
    /// Inverse kinematics.
    pub ik: Duration,
}

/// `lost` of `generated` cartons as a share (0 for an empty scene).
pub(crate) fn settle_loss_share(lost: usize, generated: usize) -> f32 {
    lost as f32 / generated.max(1) as f32
}
