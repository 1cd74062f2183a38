//! The observation-only heuristic: the centre of the highest face it can make out in the
//! agent's own 64 x 64 observation (colour and world points, the W_I mask; no
//! segmentation, no ground truth), picked with the approach that fits the face.
//!
//! How it works:
//! 1. The faces the observation shows (`crate::env::faces`): pixels of
//!    W_I grown by the way the surface looks (front, top, tilted) until a step in depth
//!    or in colour, of at least its fewest pixels.
//! 2. A face is picked with the approach that fits it, where the episode has it: a front
//!    face front-on, a top face from the top, either of them else along the normal, a
//!    tilted face along the normal; a face with no such approach is left out.
//! 3. Of the faces, those whose highest point lies within `TIE` of the highest face's
//!    compete: the one of the first approach in the episode's list wins, then the one on
//!    the right (lowest mean y), as the scripted policy's default order.
//! 4. The action is the face's pixel nearest to its centroid (u, v), on its approach's
//!    channel.
//! 5. With the episode's reach check on, an action the arm cannot reach is passed over
//!    for the next: the same face by its other approaches, then the other faces (the
//!    tied ones in step 3's order, then the rest highest first).

use super::Policy;
use crate::config::Approach;
use crate::env::faces::{self, Facing};
use crate::env::{Action, Observation, ReachCheck, Reached, UnloadEnv};

/// Faces whose tops lie within this of the highest count as equally high (m).
const TIE: f32 = 0.03;

/// The heuristic that sees only what the agent sees (see the module docs).
#[derive(Debug, Clone)]
pub struct HeuristicPolicy {
    approaches: Vec<Approach>,
    /// The episode's reach check, made on the first decision that has it on.
    reach: Option<ReachCheck>,
}

impl Default for HeuristicPolicy {
    /// The paper's front approach alone.
    fn default() -> Self {
        Self::new(&[Approach::Front])
    }
}

/// A face found in the observation.
struct Face {
    pixels: Vec<usize>,
    top: f32,
    y: f32,
    /// The channels of the approaches that pick it, best first.
    channels: Vec<usize>,
}

impl HeuristicPolicy {
    /// The heuristic for episodes with `approaches` (in channel order).
    pub fn new(approaches: &[Approach]) -> Self {
        Self {
            approaches: approaches.to_vec(),
            reach: None,
        }
    }

    /// The channels that pick a face of `facing`, best first: the episode's approaches
    /// for it.
    fn channels(&self, facing: Facing) -> Vec<usize> {
        facing
            .approaches()
            .iter()
            .filter_map(|a| self.approaches.iter().position(|b| b == a))
            .collect()
    }

    /// Steps 1 and 2: the faces of at least `MIN_PIXELS` pixels that an approach picks.
    fn faces(&self, observation: &Observation) -> Vec<Face> {
        let point = |i: usize| faces::point(observation, i);
        faces::all(observation)
            .into_iter()
            .filter_map(|(kind, pixels)| {
                let channels = self.channels(kind);
                if channels.is_empty() {
                    return None;
                }
                let top = pixels
                    .iter()
                    .map(|&i| point(i)[2])
                    .fold(f32::NEG_INFINITY, f32::max);
                let y = pixels.iter().map(|&i| point(i)[1]).sum::<f32>() / pixels.len() as f32;
                Some(Face {
                    pixels,
                    top,
                    y,
                    channels,
                })
            })
            .collect()
    }
}

impl HeuristicPolicy {
    /// The actions by preference (steps 3 and 5): the winner of step 3 first, then every
    /// face's other approaches and the other faces, highest first. Empty with no face.
    pub fn ranked(&self, observation: &Observation) -> Vec<Action> {
        let mut found = self.faces(observation);
        let highest = found
            .iter()
            .map(|f| f.top)
            .fold(f32::NEG_INFINITY, f32::max);
        let tied = |f: &Face| f.top >= highest - TIE;
        found.sort_by(|a, b| {
            tied(b)
                .cmp(&tied(a))
                .then_with(|| match tied(a) {
                    true => a.channels[0].cmp(&b.channels[0]),
                    false => b.top.total_cmp(&a.top),
                })
                .then(a.y.total_cmp(&b.y))
        });
        found
            .iter()
            .flat_map(|face| {
                let aim = faces::aim_at_face(&face.pixels, 0.0).index();
                face.channels.iter().map(move |&c| Action::at(c, aim))
            })
            .collect()
    }
}

impl HeuristicPolicy {
    /// Step 5 with `reach` (none: the first action of step 3): the first ranked action
    /// the arm reaches, as chosen and as taken (its aim); with none reachable, or no
    /// face, [`Policy::act`]'s, as it is.
    pub fn reached(&self, observation: &Observation, reach: Option<&mut ReachCheck>) -> Reached {
        let ranked = self.ranked(observation);
        let first = first_or_safe(&ranked, observation);
        reach
            .and_then(|reach| reach.first_reached(observation, ranked))
            .unwrap_or(Reached::as_is(first))
    }
}

/// The first of `ranked`; with none (no face in sight), any pixel in W_I, else the first
/// (the episode then removes the top parcel).
fn first_or_safe(ranked: &[Action], observation: &Observation) -> Action {
    ranked.first().copied().unwrap_or_else(|| {
        let safe = observation
            .workspace_mask
            .iter()
            .position(|&m| m)
            .unwrap_or(0);
        Action::from_index(safe)
    })
}

impl Policy for HeuristicPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        first_or_safe(&self.ranked(observation), observation)
    }

    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        if !env.config().episode.reach_check {
            return self.act(observation);
        }
        let mut reach = self.reach.take().unwrap_or_else(|| env.reach_check());
        let reached = self.reached(observation, Some(&mut reach));
        self.reach = Some(reach);
        reached.taken
    }
}
