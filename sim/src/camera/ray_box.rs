//! Ray against oriented box, for rays that all start at the camera centre.
//!
//! A ray from outside a box enters it through one of the faces turned towards the
//! camera (at most three). For each such face the test is division-free: the ray
//! `o + t d` meets the plane `x_a = p` at `t = (p - o_a) / d_a`, and the hit lies on the
//! face iff `|o_b d_a + (p - o_a) d_b| <= h_b |d_a|` for both other axes `b`.

use nalgebra::{Matrix3, Vector3};

use super::pinhole::CameraPose;
use super::scene_box::SceneBox;

/// A box prepared for rays from the camera centre.
pub(super) struct RayBox {
    /// World-to-box rotation.
    to_box: Matrix3<f32>,
    /// The faces turned towards the camera; the first `count` are used.
    faces: [FrontFace; 3],
    count: usize,
}

/// One face turned towards the camera, in the box frame.
#[derive(Clone, Copy, Default)]
struct FrontFace {
    /// Axis of the face normal and the two other axes.
    axis: usize,
    others: [usize; 2],
    /// Face plane coordinate minus the camera's, along `axis`.
    offset: f32,
    /// The camera's coordinates along `others`.
    origin: [f32; 2],
    /// Half extents along `others`.
    half: [f32; 2],
    /// Face code: `2 * axis` for the `-axis` face, `2 * axis + 1` for `+axis`.
    code: u8,
}

impl RayBox {
    pub(super) fn new(b: &SceneBox, camera: &CameraPose) -> Self {
        let to_box = b.rotation.inverse().to_rotation_matrix().into_inner();
        let origin = to_box * (camera.position - b.center);
        let h = b.half_extents;
        let mut faces = [FrontFace::default(); 3];
        let mut count = 0;
        for axis in 0..3 {
            if origin[axis].abs() <= h[axis] {
                continue;
            }
            let plus = origin[axis] > 0.0;
            let others = [(axis + 1) % 3, (axis + 2) % 3];
            faces[count] = FrontFace {
                axis,
                others,
                offset: h[axis].copysign(origin[axis]) - origin[axis],
                origin: others.map(|o| origin[o]),
                half: others.map(|o| h[o]),
                code: 2 * axis as u8 + u8::from(plus),
            };
            count += 1;
        }
        Self {
            to_box,
            faces,
            count,
        }
    }

    /// Ray parameter and face code (see [`FrontFace`]) where the ray `camera + t * dir`
    /// enters the box, if that is in `[t_min, t_max)`.
    #[inline]
    pub(super) fn hit(&self, dir: &Vector3<f32>, t_min: f32, t_max: f32) -> Option<(f32, u8)> {
        let d = self.to_box * dir;
        for f in &self.faces[..self.count] {
            let da = d[f.axis];
            // The ray must head towards the face plane.
            if da * f.offset <= 0.0 {
                continue;
            }
            let on_face = (0..2).all(|i| {
                (f.origin[i] * da + f.offset * d[f.others[i]]).abs() <= f.half[i] * da.abs()
            });
            if on_face {
                let t = f.offset / da;
                return (t >= t_min && t < t_max).then_some((t, f.code));
            }
        }
        None
    }
}

/// The outward normal of face `code` (see [`FrontFace`]) in the box frame.
pub(super) fn face_normal(code: u8) -> Vector3<f32> {
    let mut n = Vector3::zeros();
    n[usize::from(code / 2)] = if code.is_multiple_of(2) { -1.0 } else { 1.0 };
    n
}
