//! Ray against oriented box: the slab test in the box's frame.

use nalgebra::{Matrix3, Vector3};

use super::pinhole::CameraPose;
use super::scene_box::SceneBox;

/// A box prepared for rays that all start at the camera centre.
pub(super) struct RayBox {
    /// World-to-box rotation.
    to_box: Matrix3<f32>,
    /// The camera centre in the box frame.
    origin: Vector3<f32>,
    half: Vector3<f32>,
}

impl RayBox {
    pub(super) fn new(b: &SceneBox, camera: &CameraPose) -> Self {
        let to_box = b.rotation.inverse().to_rotation_matrix().into_inner();
        Self {
            to_box,
            origin: to_box * (camera.position - b.center),
            half: b.half_extents,
        }
    }

    /// Ray parameter and face of the entry point of the ray `camera + t * dir` if it lies
    /// in `[t_min, t_max)`. Face `2a` is the box's `-a` face, `2a + 1` its `+a` face.
    #[inline]
    pub(super) fn hit(&self, dir: &Vector3<f32>, t_min: f32, t_max: f32) -> Option<(f32, u8)> {
        let d = self.to_box * dir;
        let mut t_near = f32::NEG_INFINITY;
        let mut t_far = f32::INFINITY;
        let mut face = 0;
        for a in 0..3 {
            let inv = 1.0 / d[a];
            let t0 = (-self.half[a] - self.origin[a]) * inv;
            let t1 = (self.half[a] - self.origin[a]) * inv;
            let (enter, exit) = if inv >= 0.0 { (t0, t1) } else { (t1, t0) };
            if enter > t_near {
                t_near = enter;
                // Travelling towards -a, the ray enters through the +a face.
                face = 2 * a as u8 + u8::from(inv < 0.0);
            }
            t_far = t_far.min(exit);
        }
        (t_near <= t_far && t_near >= t_min && t_near < t_max).then_some((t_near, face))
    }
}

/// The outward normal of face `face` (see [`RayBox::hit`]) in the box frame.
pub(super) fn face_normal(face: u8) -> Vector3<f32> {
    let mut n = Vector3::zeros();
    n[usize::from(face / 2)] = if face % 2 == 0 { -1.0 } else { 1.0 };
    n
}
