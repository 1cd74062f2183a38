//! The observation-only heuristic: the centre of the highest front face it can make out
//! in the agent's own 64 x 64 observation (colour and world points, the W_I mask; no
//! segmentation, no ground truth).
//!
//! How it works:
//! 1. A pixel is on a front face when its point lies in W_I and its right and lower
//!    neighbours' points (where seen) lie within `FLAT` of it along x: the surface there
//!    faces the robot. Top faces and the floor run along x and drop out.
//! 2. Front pixels are grown into faces from a seed pixel: a 4-neighbour joins when its
//!    point lies within `FLAT` of its neighbour's along x and its colour within `EDGE`
//!    (sum of |dRGB|) of the face's mean colour so far: a step in depth or in colour is
//!    taken for the border between two cartons (comparing with the mean, not with the
//!    neighbour, keeps the blended pixels along a border from bridging two faces).
//! 3. Faces smaller than `MIN_PIXELS` (tape, labels, slivers) are ignored. Of the rest,
//!    those whose highest point lies within `TIE` of the highest face's compete, and the
//!    one on the right (lowest mean y) wins, as the scripted policy's default order.
//! 4. The action is the face's pixel nearest to its centroid (u, v).

use super::Policy;
use crate::env::{Action, NUM_ACTIONS, OBS_SIDE, Observation};

/// Largest step along x between neighbouring points of one front face (m).
const FLAT: f32 = 0.03;
/// Largest colour difference (sum of |dR| + |dG| + |dB|, 8-bit) from a face's mean.
const EDGE: f32 = 30.0;
/// Fewest pixels of a face worth picking at.
const MIN_PIXELS: usize = 4;
/// Faces whose tops lie within this of the highest count as equally high (m).
const TIE: f32 = 0.03;

/// The heuristic that sees only what the agent sees (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct HeuristicPolicy;

/// A face found in the observation.
struct Face {
    pixels: Vec<usize>,
    top: f32,
    y: f32,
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
    /// Step 1: whether each pixel lies on a front face inside W_I.
    fn front(observation: &Observation) -> Vec<bool> {
        (0..NUM_ACTIONS)
            .map(|i| {
                observation.workspace_mask[i]
                    && forward_neighbours(i).all(|j| {
                        let (p, q) = (point(observation, i), point(observation, j));
                        !q[0].is_finite() || (p[0] - q[0]).abs() <= FLAT
                    })
            })
            .collect()
    }

    /// Steps 2 and 3: the faces of at least `MIN_PIXELS` pixels.
    fn faces(observation: &Observation) -> Vec<Face> {
        let front = Self::front(observation);
        let mut seen = vec![false; NUM_ACTIONS];
        let mut faces = Vec::new();
        for start in 0..NUM_ACTIONS {
            if !front[start] || seen[start] {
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
                    if !front[j] || seen[j] {
                        continue;
                    }
                    let n = pixels.len() as f32;
                    let c = color(observation, j);
                    let step: f32 = (0..3).map(|k| (c[k] - sum[k] / n).abs()).sum();
                    let flat = (point(observation, i)[0] - point(observation, j)[0]).abs() <= FLAT;
                    if flat && step <= EDGE {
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
                faces.push(Face { pixels, top, y });
            }
        }
        faces
    }
}

impl Policy for HeuristicPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        let faces = Self::faces(observation);
        let highest = faces
            .iter()
            .map(|f| f.top)
            .fold(f32::NEG_INFINITY, f32::max);
        let Some(face) = faces
            .iter()
            .filter(|f| f.top >= highest - TIE)
            .min_by(|a, b| a.y.total_cmp(&b.y))
        else {
            // No face in sight: any pixel in W_I, else the first (the episode then
            // removes the top parcel).
            let safe = observation
                .workspace_mask
                .iter()
                .position(|&m| m)
                .unwrap_or(0);
            return Action::from_index(safe);
        };
        super::aim_at_face(&face.pixels, 0.0)
    }
}
