//! The reach check: whether the arm can reach an action's pick path, judged from the
//! observation alone (the pixel's point, the approach, the surface normal the depth image
//! gives) and the arm's own kinematics: the contact pose, the lift and the line to the
//! post-pick waypoint, and the pre-pick waypoint, within the joint limits and above the
//! floor. The parcel's depth behind the face is not seen, so the pull-out is taken as
//! none, and the arm is planned from its rest: a pick the check passes can still fail,
//! and one it refuses usually fails as "pre-pick: unreachable". Verdicts are kept per
//! approach and 2 cm cell of the point (and 0.1 of the normal's components for the
//! normal approach), planned at the first point asked in the cell, for the life of the
//! check: one episode in `unload eval` and `unload generalize`, one evaluation in the
//! evaluator, the whole run in an actor.

use super::faces::{self, face_centre};
use super::unload_env::pick_axis;
use super::{Action, Observation, SealAim, Workspace};
use crate::config::{Approach, EnvConfig};
use crate::planner::Robot;
use nalgebra::Point3;
use std::collections::HashMap;

/// The cell side of the kept verdicts (m).
const CELL: f32 = 0.02;
/// The cell side of the normal's components in the kept verdicts.
const NORMAL_CELL: f32 = 0.1;

/// Verdicts kept at most; beyond, they are forgotten and planned again (a long run's
/// memory stays bounded: a few MB).
const MAX_VERDICTS: usize = 100_000;

/// Most fresh plans [`ReachCheck::first_reachable`] makes for one decision (verdicts
/// already kept are free): each refused one costs every seed's inverse kinematics. On
/// held-out messy heaps 12 left a trained policy a third of its unreachable picks (every
/// one tried refused), 48 as few as 200 (without an aim; with one, a candidate's aim and
/// the candidate itself share the budget).
pub const MAX_PLANS: usize = 48;

/// Checks actions against the arm's reach; built by [`super::UnloadEnv::reach_check`].
#[derive(Debug, Clone)]
pub struct ReachCheck {
    config: EnvConfig,
    /// Where the camera stands (the normal approach's normals face it).
    viewer: [f32; 3],
    workspace: Workspace,
    robot: Robot,
    /// The episode's aim, where it has one.
    aim: Option<Aim>,
    verdicts: HashMap<(u8, [i32; 3], [i32; 3]), bool>,
    /// Fresh plans made so far.
    plans: usize,
}

impl ReachCheck {
    pub(super) fn new(
        config: EnvConfig,
        viewer: [f32; 3],
        workspace: Workspace,
        robot: Robot,
        aim: Option<Aim>,
    ) -> Self {
        Self {
            aim,
            config,
            viewer,
            workspace,
            robot,
            verdicts: HashMap::new(),
            plans: 0,
        }
    }

    /// Whether the arm reaches the pick path of `action` in `observation`: false for a
    /// pixel outside the image, a channel the episode lacks, a pixel outside W_I (or the
    /// observation's mask, which can leave out more), an approach that does not fit the
    /// surface there where the episode asks ([`crate::config::EpisodeConfig::fit_approach`]) or
    /// seeing nothing, and the normal approach where the observation gives no normal.
    pub fn reachable(&mut self, observation: &Observation, action: Action) -> bool {
        if !action.is_valid() {
            return false;
        }
        let Some(&approach) = self
            .config
            .episode
            .approaches
            .get(usize::from(action.channel))
        else {
            return false;
        };
        let p = observation.point(action);
        if !self.workspace.contains(p) || !observation.workspace_mask[action.index()] {
            return false;
        }
        if self.config.episode.fit_approach && !faces::fits(observation, action.index(), approach) {
            return false;
        }
        let Some(axis) = pick_axis(&self.config, self.viewer, observation, action, approach) else {
            return false;
        };
        let cell = p.map(|c| (c / CELL).round() as i32);
        let normal = match approach {
            Approach::Normal => {
                let d = axis.direction;
                [d.x, d.y, d.z].map(|c| (c as f32 / NORMAL_CELL).round() as i32)
            }
            _ => [0; 3],
        };
        let key = (action.channel, cell, normal);
        if let Some(&verdict) = self.verdicts.get(&key) {
            return verdict;
        }
        self.robot.reset();
        let [x, y, z] = p.map(f64::from);
        let verdict = self.robot.plan_path(Point3::new(x, y, z), &axis).is_ok();
        if self.verdicts.len() >= MAX_VERDICTS {
            self.verdicts.clear();
        }
        self.verdicts.insert(key, verdict);
        self.plans += 1;
        verdict
    }

    /// The pick taken for the first of `candidates` (best first) the arm reaches
    /// ([`Self::first_reached`]).
    pub fn first_reachable(
        &mut self,
        observation: &Observation,
        candidates: impl IntoIterator<Item = Action>,
    ) -> Option<Action> {
        self.first_reached(observation, candidates)
            .map(|reached| reached.taken)
    }

    /// The first of `candidates` (best first) the arm reaches and the pick taken for it,
    /// trying at most [`MAX_PLANS`] fresh plans; None when none of those tried is
    /// reachable. With an aim on, each candidate is tried at its aim ([`Self::aim`]) first.
    pub fn first_reached(
        &mut self,
        observation: &Observation,
        candidates: impl IntoIterator<Item = Action>,
    ) -> Option<Reached> {
        let budget = self.plans + MAX_PLANS;
        for action in candidates {
            let aimed = self.aim(observation, action);
            let tries = if aimed == action { 1 } else { 2 };
            for tried in [aimed, action].into_iter().take(tries) {
                if self.plans >= budget {
                    return None;
                }
                if self.reachable(observation, tried) {
                    return Some(Reached {
                        chosen: action,
                        taken: tried,
                    });
                }
            }
        }
        None
    }

    /// `action` moved by the episode's aim where it has one, else `action`.
    pub fn aim(&self, observation: &Observation, action: Action) -> Action {
        match &self.aim {
            None => action,
            Some(Aim::Seal(seal)) => seal.aim(observation, action),
            Some(Aim::FaceCentre) => face_centre(observation, action),
        }
    }
}

/// A candidate the arm reaches and the pick taken for it ([`ReachCheck::first_reached`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Reached {
    /// The candidate as given: the policy's choice, what the replay stores.
    pub chosen: Action,
    /// The pick taken for it: its aim, or the candidate itself where the aim is out of
    /// reach or the episode has none.
    pub taken: Action,
}

impl Reached {
    /// A choice taken as it is.
    pub fn as_is(action: Action) -> Self {
        Self {
            chosen: action,
            taken: action,
        }
    }
}

/// How a reach check moves each action before checking it ([`crate::config::PickAim`]).
#[derive(Debug, Clone)]
pub(super) enum Aim {
    /// [`SealAim::aim`].
    Seal(Box<SealAim>),
    /// [`face_centre`].
    FaceCentre,
}
