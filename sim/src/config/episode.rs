//! Episode config: the workspace W_I, the reward and the scripted policy (`assets/episode.toml`).

use super::approach::{Approach, check_approaches};
use super::pick_aim::PickAim;
use super::toml_file::toml_config;
use super::{finite, non_negative, positive};
use anyhow::{Result, ensure};
use serde::{Deserialize, Serialize};

/// Which reward a successful pick earns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RewardKind {
    /// R_b: 1 on success.
    Binary,
    /// R_v: 1 + lambda * z_pick on success (higher picks are worth more).
    Vertical,
    /// R_c: 1 + lambda * z of the picked parcel's centre before the pick, on success:
    /// higher parcels are worth more, a higher aim on one face is not (with a pad, an aim
    /// at a face's top edge seals half the cups).
    #[serde(rename = "parcel_centre")]
    ParcelCentre,
}

impl RewardKind {
    /// The symbol: `R_b`, `R_v` or `R_c`.
    pub fn symbol(self) -> &'static str {
        match self {
            Self::Binary => "R_b",
            Self::Vertical => "R_v",
            Self::ParcelCentre => "R_c",
        }
    }
}

impl std::str::FromStr for RewardKind {
    type Err = anyhow::Error;

    /// `binary`, `vertical` or `parcel_centre`, as in `assets/episode.toml`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "binary" => Ok(Self::Binary),
            "vertical" => Ok(Self::Vertical),
            "parcel_centre" => Ok(Self::ParcelCentre),
            _ => anyhow::bail!(
                "unknown reward {s:?}: use \"binary\" (R_b = 1 per pick), \"vertical\" \
                 (R_v = 1 + 2 z_pick) or \"parcel_centre\" (R_c = 1 + 2 z of the parcel's centre)"
            ),
        }
    }
}

/// The workspace box W_I.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceConfig {
    /// Lower corner (x, y, z).
    pub min: [f32; 3],
    /// Upper corner (x, y, z).
    pub max: [f32; 3],
}

/// Which end of the top row the scripted policy takes first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ColumnOrder {
    /// The rightmost parcel (lowest y) first: the wall is cleared right to left.
    Right,
    /// The leftmost parcel (highest y) first: the wall is cleared left to right.
    Left,
}

/// The scripted reference policy's settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScriptedConfig {
    /// Pixels above the front face's centre row to pick at.
    pub rows_above: usize,
    /// Points within this distance of a parcel's smallest x form its front face (m).
    pub face_tolerance: f32,
    /// Parcels whose faces' tops lie within this height of the highest count as top (m).
    pub height_tolerance: f32,
    /// Which of the top parcels is taken first.
    pub first: ColumnOrder,
}

/// Episode rules.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    /// Reward of a successful pick.
    pub reward: RewardKind,
    /// The lambda of R_v and R_c (per metre of height).
    pub lambda: f32,
    /// A parcel other than the picked one whose centre moves further is "disturbed".
    pub disturbed_distance: f32,
    /// Height band below the highest parcel whose members count as the top row.
    pub top_tolerance: f32,
    /// The workspace W_I.
    pub workspace: WorkspaceConfig,
    /// The scripted reference policy.
    pub scripted: ScriptedConfig,
    /// The approaches an action chooses from, one Q-map channel each, in channel order.
    #[serde(default = "front_only")]
    pub approaches: Vec<Approach>,
    /// Whether the observation-only policies (learned, heuristic) check an action against
    /// the arm's reach before taking it ([`crate::env::ReachCheck`]), passing over those
    /// the arm cannot reach: where they act through `Policy::act_in` (`unload sim`,
    /// `eval`, `generalize`, the actors and the evaluator; not the Python package).
    #[serde(default)]
    pub reach_check: bool,
    /// With the reach check on, where on its face those policies aim each action before
    /// checking it ([`PickAim`]; `seal_aim = true` of earlier configs reads as `"seal"`).
    #[serde(default, alias = "seal_aim")]
    pub aim: PickAim,
    /// Whether the observation's mask also leaves out the faces where picks failed since
    /// the last successful one (each face as [`crate::env::face_centre`] grows it from the
    /// failed pick's pixel, within [`crate::env::FAILED_RADIUS`] of it, while those pixels
    /// still see what they saw), so that no policy repeats a failed pick on a scene that
    /// barely changed; never a mask left empty by it.
    #[serde(default)]
    pub mask_failed: bool,
    /// With the reach check on, whether it also refuses an approach that does not fit
    /// the surface the observation shows at the action's pixel (`front` on a face
    /// toward the robot, `top` on an upward one, `normal` on either or a tilted one: the
    /// heuristic's rule, [`crate::env::faces`]): the safety mask per channel.
    #[serde(default)]
    pub fit_approach: bool,
    /// Whether the mask a policy picks in keeps only one pixel of each face the
    /// observation shows, the one nearest its centroid ([`crate::env::face_centres`]):
    /// a choice among faces and approaches instead of among pixels. The observation's
    /// W_I mask is unchanged ([`crate::UnloadEnv::pick_mask`]).
    #[serde(default)]
    pub mask_centres: bool,
}

/// The paper's one approach.
fn front_only() -> Vec<Approach> {
    vec![Approach::Front]
}

toml_config!(EpisodeConfig, "episode config", "assets/episode.toml");

impl EpisodeConfig {
    /// Checks the values are meaningful.
    pub fn validate(&self) -> Result<()> {
        finite("lambda", &[self.lambda.into()])?;
        check_approaches("approaches", &self.approaches)?;
        positive("disturbed_distance", self.disturbed_distance.into())?;
        non_negative("top_tolerance", self.top_tolerance.into())?;
        let (min, max) = (self.workspace.min, self.workspace.max);
        finite("workspace.min", &min.map(f64::from))?;
        finite("workspace.max", &max.map(f64::from))?;
        non_negative(
            "scripted.face_tolerance",
            self.scripted.face_tolerance.into(),
        )?;
        non_negative(
            "scripted.height_tolerance",
            self.scripted.height_tolerance.into(),
        )?;
        ensure!(
            self.reach_check || self.aim == PickAim::None,
            "aim = \"{}\" needs reach_check = true (the aim is tried through the reach check): set both, or aim = \"none\"",
            self.aim
        );
        ensure!(
            self.reach_check || !self.fit_approach,
            "fit_approach = true needs reach_check = true (the fit is checked with the reach): \
             set both, or fit_approach = false"
        );
        ensure!(
            (0..3).all(|i| min[i] < max[i]),
            "workspace.min {min:?} must be below workspace.max {max:?} on every axis"
        );
        Ok(())
    }

    /// The reward of a pick at height `z_pick` of a parcel whose centre stood at
    /// `z_parcel` that succeeded or not.
    pub fn reward(&self, success: bool, z_pick: f32, z_parcel: f32) -> f32 {
        match (success, self.reward) {
            (false, _) => 0.0,
            (true, RewardKind::Binary) => 1.0,
            (true, RewardKind::Vertical) => 1.0 + self.lambda * z_pick,
            (true, RewardKind::ParcelCentre) => 1.0 + self.lambda * z_parcel,
        }
    }
}
