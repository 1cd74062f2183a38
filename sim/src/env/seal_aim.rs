//! The seal aim: how many of the pad's cups would seal with an action, estimated from the
//! observation alone, and the pixel near an action's where the estimate is highest.
//!
//! A cup counts when its centre and four rim points (one cup radius along each of the
//! pad's axes), laid on the plane through the pixel's point across the tool axis, project
//! onto pixels that see a point within [`PLANE`] of that plane, in a colour within
//! [`EDGE`] of the aimed pixel's: the cup's lip then lies on the same flat face. A step in
//! depth or colour marks the face's border; two flush cartons of one colour look like one
//! face, so the estimate can count cups that the simulator's rule (the lip on the picked
//! carton's face) does not.
//!
//! [`SealAim::aim`] moves an action to the pixel within [`AIM_RADIUS`] on the same face
//! (4-connected to the action's through pixels whose points lie within [`PLANE`] of its
//! plane, in a colour within [`EDGE`] of its) where the estimate is highest, the nearest
//! of those tied: the policy chooses the face, the aim where on it the pad goes.
//!
//! The pad is the one of the environment's family; on the blend, whose paper walls are
//! picked with the paper's single cup, those walls are estimated with the pad too.

use super::faces::{color, neighbours};
use super::unload_env::pick_axis;
use super::{Action, OBS_SIDE, Observation};
use crate::camera::Camera;
use crate::config::{Approach, EnvConfig, PadConfig};
use crate::planner::PickAxis;
use nalgebra::{Point3, Vector3};

/// Largest distance from the face plane of a point on the face (m).
const PLANE: f32 = 0.02;
/// Largest colour difference (sum of |dR| + |dG| + |dB|, 8-bit) on one face.
const EDGE: f32 = 30.0;
/// Pixels searched on each side of the action's, in rows and columns.
pub const AIM_RADIUS: usize = 4;

/// The seal estimate of an environment's pad seen by its camera; built by
/// [`super::UnloadEnv::seal_aim`].
#[derive(Debug, Clone)]
pub struct SealAim {
    config: EnvConfig,
    /// Where the camera stands (the normal approach's normals face it).
    viewer: [f32; 3],
    camera: Camera,
    cups: Vec<[f32; 2]>,
    cup_radius: f32,
}

impl SealAim {
    pub(super) fn new(config: EnvConfig, camera: Camera, pad: &PadConfig) -> Self {
        Self {
            config,
            viewer: camera.position().into(),
            camera,
            cups: pad.cups.clone(),
            cup_radius: pad.cup_radius,
        }
    }

    /// Cups of the pad whose lip the observation shows on the face at `action`'s pixel
    /// (see the module docs); 0 where the pixel sees nothing or the action has no axis.
    pub fn sealed(&self, observation: &Observation, action: Action) -> usize {
        if !action.is_valid() {
            return 0;
        }
        match self.axis(observation, action) {
            Some(axis) => self.sealed_along(observation, action, &axis),
            None => 0,
        }
    }

    /// The tool axis of `action`, None for a channel the episode lacks or a normal the
    /// observation does not give.
    fn axis(&self, observation: &Observation, action: Action) -> Option<PickAxis> {
        let approach = *self
            .config
            .episode
            .approaches
            .get(usize::from(action.channel))?;
        pick_axis(&self.config, self.viewer, observation, action, approach)
    }

    /// [`Self::sealed`] with the tool along `axis` (its first orientation).
    fn sealed_along(&self, observation: &Observation, action: Action, axis: &PickAxis) -> usize {
        if !action.is_valid() {
            return 0;
        }
        let i = action.index();
        let p = Vector3::from(observation.point(action));
        if !p.iter().all(|c| c.is_finite()) {
            return 0;
        }
        let Some(orientation) = axis.orientations.first() else {
            return 0;
        };
        let rotation = orientation.rotation().cast::<f32>();
        let normal = axis.direction.cast::<f32>();
        let (along_y, along_z) = (rotation * Vector3::y(), rotation * Vector3::z());
        let color = color(observation, i);
        let r = self.cup_radius;
        let lies_on_face = |q: Vector3<f32>| {
            let Some((u, v)) = self.camera.project_observation(Point3::from(q)) else {
                return false;
            };
            if !(0.0..OBS_SIDE as f32).contains(&u) || !(0.0..OBS_SIDE as f32).contains(&v) {
                return false;
            }
            on_face(
                observation,
                v as usize * OBS_SIDE + u as usize,
                p,
                normal,
                color,
            )
        };
        self.cups
            .iter()
            .filter(|&&[y, z]| {
                let centre = p + along_y * y + along_z * z;
                [(0.0, 0.0), (r, 0.0), (-r, 0.0), (0.0, r), (0.0, -r)]
                    .iter()
                    .all(|&(dy, dz)| lies_on_face(centre + along_y * dy + along_z * dz))
            })
            .count()
    }

    /// The pixel on `action`'s channel within [`AIM_RADIUS`] of its pixel, on the same
    /// face, where [`Self::sealed`] is highest (the nearest of those tied; `action` itself
    /// when its axis is unknown).
    pub fn aim(&self, observation: &Observation, action: Action) -> Action {
        if !action.is_valid() {
            return action;
        }
        let Some(axis) = self.axis(observation, action) else {
            return action;
        };
        let tilted =
            self.config.episode.approaches[usize::from(action.channel)] == Approach::Normal;
        let p = Vector3::from(observation.point(action));
        let normal = axis.direction.cast::<f32>();
        let color = color(observation, action.index());
        let (u0, v0) = (usize::from(action.u), usize::from(action.v));
        let same_face = |a: Action| on_face(observation, a.index(), p, normal, color);
        let inside = |c: usize, c0: usize| c.abs_diff(c0) <= AIM_RADIUS;
        let mut best = (self.sealed_along(observation, action, &axis), 0, action);
        // The face: the pixels of the window 4-connected to the action's through the face.
        let mut seen = vec![action.index()];
        let mut open = vec![action.index()];
        while let Some(i) = open.pop() {
            for j in neighbours(i) {
                let a = Action::at(usize::from(action.channel), j);
                if seen.contains(&j)
                    || !observation.workspace_mask[j]
                    || !inside(usize::from(a.u), u0)
                    || !inside(usize::from(a.v), v0)
                    || !same_face(a)
                {
                    continue;
                }
                seen.push(j);
                open.push(j);
                let sealed = match tilted {
                    true => self.sealed(observation, a),
                    false => self.sealed_along(observation, a, &axis),
                };
                let distance =
                    usize::from(a.u).abs_diff(u0).pow(2) + usize::from(a.v).abs_diff(v0).pow(2);
                if (sealed, std::cmp::Reverse(distance), std::cmp::Reverse(j))
                    > (
                        best.0,
                        std::cmp::Reverse(best.1),
                        std::cmp::Reverse(best.2.index()),
                    )
                {
                    best = (sealed, distance, a);
                }
            }
        }
        best.2
    }
}

/// Whether pixel `i` sees a point within [`PLANE`] of the plane through `p` across
/// `normal`, in a colour within [`EDGE`] of `color`: the same flat face.
fn on_face(
    observation: &Observation,
    i: usize,
    p: Vector3<f32>,
    normal: Vector3<f32>,
    color: [f32; 3],
) -> bool {
    let q = Vector3::from(observation.point(Action::from_index(i)));
    q.iter().all(|c| c.is_finite())
        && (q - p).dot(&normal).abs() <= PLANE
        && difference(color, super::faces::color(observation, i)) <= EDGE
}

/// Sum of the channels' absolute differences.
fn difference(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|c| (a[c] - b[c]).abs()).sum()
}
