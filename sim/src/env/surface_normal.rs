//! The surface normal at a pixel, from the observation's points alone: what the
//! `normal` approach picks along.

use super::{OBS_SIDE, Observation};
use nalgebra::Vector3;

/// Neighbouring points further apart than this lie on different surfaces (m).
const SAME_SURFACE: f32 = 0.1;

impl Observation {
    /// The unit normal of the surface seen at pixel `pixel` (v * 64 + u), pointing
    /// towards `viewer` (the camera): the cross product of the steps to the pixel's
    /// neighbours along the row and along the column (the step on whichever side stays
    /// on the surface). `None` where the pixel or both neighbours of a direction see
    /// nothing or another surface.
    pub fn surface_normal(&self, pixel: usize, viewer: [f32; 3]) -> Option<Vector3<f32>> {
        let point = |i: usize| {
            let p = Vector3::new(self.xyz[3 * i], self.xyz[3 * i + 1], self.xyz[3 * i + 2]);
            p.iter().all(|c| c.is_finite()).then_some(p)
        };
        let here = point(pixel)?;
        let (u, v) = (pixel % OBS_SIDE, pixel / OBS_SIDE);
        // The step to the neighbour after (else before) along one image direction.
        let step = |after: Option<usize>, before: Option<usize>| {
            let near = |j: Option<usize>| {
                let d = point(j?)? - here;
                (d.norm() <= SAME_SURFACE).then_some(d)
            };
            near(after).or_else(|| near(before).map(|d| -d))
        };
        let along_row = step(
            (u + 1 < OBS_SIDE).then_some(pixel + 1),
            (u > 0).then(|| pixel - 1),
        )?;
        let along_column = step(
            (v + 1 < OBS_SIDE).then_some(pixel + OBS_SIDE),
            (v > 0).then(|| pixel - OBS_SIDE),
        )?;
        let normal = along_row.cross(&along_column).try_normalize(1e-9)?;
        let to_viewer = Vector3::from(viewer) - here;
        Some(if normal.dot(&to_viewer) < 0.0 {
            -normal
        } else {
            normal
        })
    }
}
