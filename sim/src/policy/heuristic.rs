//! The observation-only heuristic: the centre of the highest face it can make out in the
//! agent's own 64 x 64 observation (colour and world points, the W_I mask; no
//! segmentation, no ground truth), picked with the approach that fits the face.
//!
//! How it works:
//! 1. A pixel in W_I is on a front face when its right and lower neighbours' points
//!    (where seen) lie within `FLAT` of it along x: the surface there faces the robot.
//!    Otherwise it is on a top face when they lie within `FLAT` of it along z; otherwise
//!    it is on a tilted face. The floor lies outside W_I.
//! 2. Pixels of one kind are grown into faces from a seed pixel: a 4-neighbour of the
//!    same kind joins when its point lies within `FLAT` of its neighbour's along x (front),
//!    along z (top) or within `NEAR` (tilted), and its colour within `EDGE` (sum of |dRGB|)
//!    of the face's mean colour so far: a step in depth or in colour is taken for the
//!    border between two cartons (comparing with the mean, not with the neighbour, keeps
//!    the blended pixels along a border from bridging two faces).
//! 3. A face is picked with the approach that fits it, where the episode has it: a front
//!    face front-on, a top face from the top, either of them else along the normal, a
//!    tilted face along the normal; a face with no such approach is left out.
//! 4. Faces smaller than `MIN_PIXELS` (tape, labels, slivers) are ignored. Of the rest,
//!    those whose highest point lies within `TIE` of the highest face's compete: the one
//!    of the first approach in the episode's list wins, then the one on the right (lowest
//!    mean y), as the scripted policy's default order.
//! 5. The action is the face's pixel nearest to its centroid (u, v), on its approach's
//!    channel.
//! 6. With the episode's reach check on, an action the arm cannot reach is passed over
//!    for the next: the same face by its other approaches, then the other faces (the
//!    tied ones in step 4's order, then the rest highest first).

use super::Policy;
use crate::config::Approach;
use crate::env::{Action, NUM_ACTIONS, OBS_SIDE, Observation, ReachCheck, UnloadEnv};

/// Largest step along x (front) or z (top) between neighbouring points of one face (m).
const FLAT: f32 = 0.03;
/// Largest distance between neighbouring points of one tilted face (m).
const NEAR: f32 = 0.08;
/// Largest colour difference (sum of |dR| + |dG| + |dB|, 8-bit) from a face's mean.
const EDGE: f32 = 30.0;
/// Fewest pixels of a face worth picking at.
const MIN_PIXELS: usize = 4;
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

/// Which way a face looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Facing {
    Front,
    Top,
    Tilted,
}

impl Facing {
    /// The approaches that pick such a face, best first.
    fn approaches(self) -> &'static [Approach] {
        match self {
            Self::Front => &[Approach::Front, Approach::Normal],
            Self::Top => &[Approach::Top, Approach::Normal],
            Self::Tilted => &[Approach::Normal],
        }
    }

    /// Whether neighbouring points `p` and `q` lie on one face of this kind.
    fn joins(self, p: [f32; 3], q: [f32; 3]) -> bool {
        match self {
            Self::Front => (p[0] - q[0]).abs() <= FLAT,
            Self::Top => (p[2] - q[2]).abs() <= FLAT,
            Self::Tilted => (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>() <= NEAR * NEAR,
        }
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

fn point(observation: &Observation, i: usize) -> [f32; 3] {
    [
        observation.xyz[3 * i],
        observation.xyz[3 * i + 1],
        observation.xyz[3 * i + 2],
    ]
}

fn color(observation: &Observation, i: usize) -> [f32; 3] {
    std::array::from_fn(|c| f32::from(observation.rgb[3 * i + c]))
}

/// The right and lower neighbours of pixel `i`.
fn forward_neighbours(i: usize) -> impl Iterator<Item = usize> {
    let (u, v) = (i % OBS_SIDE, i / OBS_SIDE);
    [
        (u + 1 < OBS_SIDE).then_some(i + 1),
        (v + 1 < OBS_SIDE).then_some(i + OBS_SIDE),
    ]
    .into_iter()
    .flatten()
}

/// The 4-neighbours of pixel `i`.
fn neighbours(i: usize) -> impl Iterator<Item = usize> {
    let (u, v) = (i % OBS_SIDE, i / OBS_SIDE);
    [(u > 0).then(|| i - 1), (v > 0).then(|| i - OBS_SIDE)]
        .into_iter()
        .flatten()
        .chain(forward_neighbours(i))
}

impl HeuristicPolicy {
    /// The heuristic for episodes with `approaches` (in channel order).
    pub fn new(approaches: &[Approach]) -> Self {
        Self {
            approaches: approaches.to_vec(),
            reach: None,
        }
    }

    /// Step 1: which way the surface at each pixel inside W_I looks.
    fn facing(observation: &Observation) -> Vec<Option<Facing>> {
        let flat_along = |i: usize, k: usize| {
            forward_neighbours(i).all(|j| {
                let (p, q) = (point(observation, i), point(observation, j));
                !q[0].is_finite() || (p[k] - q[k]).abs() <= FLAT
            })
        };
        (0..NUM_ACTIONS)
            .map(|i| {
                observation.workspace_mask[i].then(|| {
                    if flat_along(i, 0) {
                        Facing::Front
                    } else if flat_along(i, 2) {
                        Facing::Top
                    } else {
                        Facing::Tilted
                    }
                })
            })
            .collect()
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

    /// Steps 2 to 4: the faces of at least `MIN_PIXELS` pixels that an approach picks.
    fn faces(&self, observation: &Observation) -> Vec<Face> {
        let facing = Self::facing(observation);
        let mut seen = vec![false; NUM_ACTIONS];
        let mut faces = Vec::new();
        for start in 0..NUM_ACTIONS {
            let Some(kind) = facing[start] else {
                continue;
            };
            let channels = self.channels(kind);
            if channels.is_empty() {
                continue;
            }
            if seen[start] {
                continue;
            }
            seen[start] = true;
            let mut pixels = vec![start];
            let mut sum = color(observation, start);
            let mut next = 0;
            while next < pixels.len() {
                let i = pixels[next];
                next += 1;
                for j in neighbours(i) {
                    if facing[j] != Some(kind) || seen[j] {
                        continue;
                    }
                    let n = pixels.len() as f32;
                    let c = color(observation, j);
                    let step: f32 = (0..3).map(|k| (c[k] - sum[k] / n).abs()).sum();
                    if kind.joins(point(observation, i), point(observation, j)) && step <= EDGE {
                        seen[j] = true;
                        pixels.push(j);
                        sum = std::array::from_fn(|k| sum[k] + c[k]);
                    }
                }
            }
            if pixels.len() >= MIN_PIXELS {
                let top = pixels
                    .iter()
                    .map(|&i| point(observation, i)[2])
                    .fold(f32::NEG_INFINITY, f32::max);
                let y = pixels
                    .iter()
                    .map(|&i| point(observation, i)[1])
                    .sum::<f32>()
                    / pixels.len() as f32;
                faces.push(Face {
                    pixels,
                    top,
                    y,
                    channels,
                });
            }
        }
        faces
    }
}

impl HeuristicPolicy {
    /// The actions by preference (steps 4 and 6): the winner of step 4 first, then every
    /// face's other approaches and the other faces, highest first. Empty with no face.
    fn ranked(&self, observation: &Observation) -> Vec<Action> {
        let mut faces = self.faces(observation);
        let highest = faces
            .iter()
            .map(|f| f.top)
            .fold(f32::NEG_INFINITY, f32::max);
        let tied = |f: &Face| f.top >= highest - TIE;
        faces.sort_by(|a, b| {
            tied(b)
                .cmp(&tied(a))
                .then_with(|| match tied(a) {
                    true => a.channels[0].cmp(&b.channels[0]),
                    false => b.top.total_cmp(&a.top),
                })
                .then(a.y.total_cmp(&b.y))
        });
        faces
            .iter()
            .flat_map(|face| {
                let aim = super::aim_at_face(&face.pixels, 0.0).index();
                face.channels.iter().map(move |&c| Action::at(c, aim))
            })
            .collect()
    }
}

impl Policy for HeuristicPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        self.ranked(observation)
            .first()
            .copied()
            .unwrap_or_else(|| {
                // No face in sight: any pixel in W_I, else the first (the episode then
                // removes the top parcel).
                let safe = observation
                    .workspace_mask
                    .iter()
                    .position(|&m| m)
                    .unwrap_or(0);
                Action::from_index(safe)
            })
    }

    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        if !env.config().episode.reach_check {
            return self.act(observation);
        }
        let ranked = self.ranked(observation);
        let reach = self.reach.get_or_insert_with(|| env.reach_check());
        match reach.first_reachable(observation, ranked) {
            Some(action) => action,
            None => self.act(observation),
        }
    }
}
