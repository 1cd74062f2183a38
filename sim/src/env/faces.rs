//! Faces as the observation shows them (colour, world points and the W_I mask; no
//! segmentation, no ground truth): the heuristic's faces and the face-centre aim.
//!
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
//! 3. Faces smaller than [`MIN_PIXELS`] (tape, labels, slivers) are not faces.

use super::{Action, NUM_ACTIONS, OBS_SIDE, Observation};
use crate::config::Approach;

/// Largest step along x (front) or z (top) between neighbouring points of one face (m).
const FLAT: f32 = 0.03;
/// Largest distance between neighbouring points of one tilted face (m).
const NEAR: f32 = 0.08;
/// Largest colour difference (sum of |dR| + |dG| + |dB|, 8-bit) from a face's mean.
const EDGE: f32 = 30.0;
/// Fewest pixels of a face.
pub(crate) const MIN_PIXELS: usize = 4;

/// Which way a face looks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Facing {
    Front,
    Top,
    Tilted,
}

impl Facing {
    /// The approaches that pick such a face, best first.
    pub(crate) fn approaches(self) -> &'static [Approach] {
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

/// The world point of pixel `i`.
pub(crate) fn point(observation: &Observation, i: usize) -> [f32; 3] {
    [
        observation.xyz[3 * i],
        observation.xyz[3 * i + 1],
        observation.xyz[3 * i + 2],
    ]
}

/// The colour of pixel `i`.
pub(crate) fn color(observation: &Observation, i: usize) -> [f32; 3] {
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
pub(crate) fn neighbours(i: usize) -> impl Iterator<Item = usize> {
    let (u, v) = (i % OBS_SIDE, i / OBS_SIDE);
    [(u > 0).then(|| i - 1), (v > 0).then(|| i - OBS_SIDE)]
        .into_iter()
        .flatten()
        .chain(forward_neighbours(i))
}

/// Step 1: which way the surface at each pixel inside W_I looks.
pub(crate) fn facing(observation: &Observation) -> Vec<Option<Facing>> {
    (0..NUM_ACTIONS)
        .map(|i| facing_at(observation, i))
        .collect()
}

/// Step 1 at pixel `i`: None outside W_I.
fn facing_at(observation: &Observation, i: usize) -> Option<Facing> {
    let flat_along = |k: usize| {
        forward_neighbours(i).all(|j| {
            let (p, q) = (point(observation, i), point(observation, j));
            !q[0].is_finite() || (p[k] - q[k]).abs() <= FLAT
        })
    };
    observation.workspace_mask[i].then(|| {
        if flat_along(0) {
            Facing::Front
        } else if flat_along(2) {
            Facing::Top
        } else {
            Facing::Tilted
        }
    })
}

/// Whether `approach` picks the surface the observation shows at pixel `i` (step 1's
/// facing there; never outside W_I).
pub(crate) fn fits(observation: &Observation, i: usize, approach: Approach) -> bool {
    facing_at(observation, i).is_some_and(|f| f.approaches().contains(&approach))
}

/// Step 2: the face grown from pixel `start` (of kind `facing[start]`, not yet `seen`)
/// through pixels not yet `seen`, marking its pixels seen; empty outside W_I.
pub(crate) fn grow(
    observation: &Observation,
    facing: &[Option<Facing>],
    start: usize,
    seen: &mut [bool],
) -> Vec<usize> {
    let Some(kind) = facing[start] else {
        return Vec::new();
    };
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
    pixels
}

/// The pixel of a face (pixel indices, at least one) nearest to its centroid raised by
/// `rows_above` rows: the aim itself when it lies on the face.
pub(crate) fn aim_at_face(pixels: &[usize], rows_above: f32) -> Action {
    let n = pixels.len() as f32;
    let u = pixels.iter().map(|&i| (i % OBS_SIDE) as f32).sum::<f32>() / n;
    let v = pixels.iter().map(|&i| (i / OBS_SIDE) as f32).sum::<f32>() / n - rows_above;
    let distance = |i: usize| {
        let (du, dv) = ((i % OBS_SIDE) as f32 - u, (i / OBS_SIDE) as f32 - v);
        du * du + dv * dv
    };
    let best = pixels
        .iter()
        .copied()
        .min_by(|&a, &b| distance(a).total_cmp(&distance(b)).then(a.cmp(&b)))
        .unwrap_or(0);
    Action::from_index(best)
}

/// Steps 1 to 3 over the whole observation: every face it shows (of at least
/// [`MIN_PIXELS`]), with the way it looks, in raster order of its first pixel.
pub(crate) fn all(observation: &Observation) -> Vec<(Facing, Vec<usize>)> {
    let facing = facing(observation);
    let mut seen = vec![false; NUM_ACTIONS];
    let mut found = Vec::new();
    for start in 0..NUM_ACTIONS {
        let Some(kind) = facing[start] else {
            continue;
        };
        if seen[start] {
            continue;
        }
        let pixels = grow(observation, &facing, start, &mut seen);
        if pixels.len() >= MIN_PIXELS {
            found.push((kind, pixels));
        }
    }
    found
}

/// One pixel per face the observation shows ([`all`]), the one nearest its centroid,
/// as one bool per pixel: the pick mask of `mask_centres`
/// ([`crate::config::EpisodeConfig::mask_centres`]). The W_I mask itself where no face is
/// seen, so that a policy always has pixels to pick from.
pub fn face_centres(observation: &Observation) -> Vec<bool> {
    let mut centres = vec![false; NUM_ACTIONS];
    for (_, face) in all(observation) {
        centres[aim_at_face(&face, 0.0).index()] = true;
    }
    if centres.contains(&true) {
        centres
    } else {
        observation.workspace_mask.clone()
    }
}

/// Rows and columns on each side of a failed pick's pixel that [`failed_pixels`] covers.
pub const FAILED_RADIUS: usize = 4;

/// A left-out pixel of a failed face comes back once its point moves further than this
/// from the one it saw (m): the parcel behind it is another.
const FAILED_MOVE: f32 = 0.03;

/// Whether a pixel that saw `before` still sees it at `now` (within [`FAILED_MOVE`]).
pub(crate) fn still_sees(before: [f32; 3], now: [f32; 3]) -> bool {
    (0..3).map(|k| (before[k] - now[k]).powi(2)).sum::<f32>() <= FAILED_MOVE * FAILED_MOVE
}

/// The pixels of the face at `i` within [`FAILED_RADIUS`] rows and columns of it: what a
/// failed pick there leaves out of the mask where `mask_failed` is on (a face can span
/// flush cartons of one colour; the window keeps their neighbours in).
pub(crate) fn failed_pixels(observation: &Observation, i: usize) -> Vec<usize> {
    let near = |j: usize| {
        (j % OBS_SIDE).abs_diff(i % OBS_SIDE) <= FAILED_RADIUS
            && (j / OBS_SIDE).abs_diff(i / OBS_SIDE) <= FAILED_RADIUS
    };
    let mut face = face_at(observation, i);
    face.retain(|&j| near(j));
    face
}

/// The face the observation shows at pixel `i` (grown as in the module docs from it);
/// empty outside W_I.
pub(crate) fn face_at(observation: &Observation, i: usize) -> Vec<usize> {
    let mut seen = vec![false; NUM_ACTIONS];
    grow(observation, &facing(observation), i, &mut seen)
}

/// The face-centre aim: `action` moved, on its channel, to the pixel nearest the centroid
/// of the face the observation shows at its pixel (grown as in the module docs);
/// `action` itself outside the image or W_I, or on a face under [`MIN_PIXELS`]. The
/// policy chooses the face and the approach, the aim where on the face the tool goes.
pub fn face_centre(observation: &Observation, action: Action) -> Action {
    if !action.is_valid() {
        return action;
    }
    let face = face_at(observation, action.index());
    if face.len() < MIN_PIXELS {
        return action;
    }
    Action::at(usize::from(action.channel), aim_at_face(&face, 0.0).index())
}
