//! Policies for tests and baselines: the scripted policy (privileged: it reads the
//! ground-truth segmentation), the search oracle (privileged: it tries picks on copies of
//! the simulator), the heuristic that sees only the observation, and two random ones.

mod heuristic;
mod oracle;
mod random;
mod scripted;

pub use heuristic::HeuristicPolicy;
pub use oracle::{OracleCost, SearchOracle};
pub use random::{RandomPolicy, SafeRandomPolicy};
pub use scripted::ScriptedPolicy;

use crate::env::faces::aim_at_face;
use crate::env::{Action, Observation, UnloadEnv};
use std::collections::BTreeMap;

/// The visible front face of every parcel in `observation`, by parcel id: the pixels of
/// the parcel that `keep` admits whose point lies within `tolerance` of the nearest
/// (smallest x) of them. Privileged: it reads the segmentation.
fn front_faces(
    observation: &Observation,
    tolerance: f32,
    keep: impl Fn(usize) -> bool,
) -> BTreeMap<i32, Vec<usize>> {
    nearest_faces(observation, tolerance, keep, |p| p[0])
}

/// The visible top face of every parcel in `observation`, by parcel id: the pixels of the
/// parcel that `keep` admits whose point lies within `tolerance` of the highest of them.
/// Privileged: it reads the segmentation.
fn top_faces(
    observation: &Observation,
    tolerance: f32,
    keep: impl Fn(usize) -> bool,
) -> BTreeMap<i32, Vec<usize>> {
    nearest_faces(observation, tolerance, keep, |p| -p[2])
}

/// Per parcel, the pixels `keep` admits whose `depth` lies within `tolerance` of the
/// parcel's smallest.
fn nearest_faces(
    observation: &Observation,
    tolerance: f32,
    keep: impl Fn(usize) -> bool,
    depth: impl Fn([f32; 3]) -> f32,
) -> BTreeMap<i32, Vec<usize>> {
    let depth_of = |i: usize| depth(observation.point(Action::from_index(i)));
    let mut parcels: BTreeMap<i32, Vec<usize>> = BTreeMap::new();
    for (i, &id) in observation.segmentation.iter().enumerate() {
        if id >= 0 && keep(i) {
            parcels.entry(id).or_default().push(i);
        }
    }
    for pixels in parcels.values_mut() {
        let nearest = pixels
            .iter()
            .map(|&i| depth_of(i))
            .fold(f32::INFINITY, f32::min);
        pixels.retain(|&i| depth_of(i) <= nearest + tolerance);
    }
    parcels
}

/// Chooses a pixel from an observation.
pub trait Policy {
    /// The action to take in `observation`.
    fn act(&mut self, observation: &Observation) -> Action;

    /// The action to take in `observation` of `env`'s running episode: what
    /// [`crate::rollout::run_episode`] asks. The oracle searches `env`'s simulator; the
    /// heuristic and the learned policy read its config for the reach check.
    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        let _ = env;
        self.act(observation)
    }
}
