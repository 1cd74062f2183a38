//! The one pinhole model used for projection and deprojection.
//!
//! Image coordinates are continuous: pixel (column i, row j) covers `[i, i+1) x [j, j+1)`
//! and its centre is `(i + 0.5, j + 0.5)`. A crop `[c0, c1) x [r0, r1)` resized to
//! `w x h` then maps `u' = (u - c0) * w / (c1 - c0)` exactly (the half-pixel-centre
//! convention of a bilinear resize), so the crop-equivalent intrinsics are
//! `fx' = fx * w / (c1 - c0)`, `cx' = (cx - c0) * w / (c1 - c0)` and alike for rows.

use nalgebra::{Point3, Rotation3, Vector3};

/// Intrinsics of one image: size in pixels, focal lengths and principal point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Pinhole {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) fx: f32,
    pub(super) fy: f32,
    pub(super) cx: f32,
    pub(super) cy: f32,
}

impl Pinhole {
    /// The intrinsics that render the crop `rows x cols` of this image resized to
    /// `width x height`.
    pub(super) fn crop_resized(
        &self,
        rows: [usize; 2],
        cols: [usize; 2],
        width: usize,
        height: usize,
    ) -> Self {
        let sx = width as f32 / (cols[1] - cols[0]) as f32;
        let sy = height as f32 / (rows[1] - rows[0]) as f32;
        Self {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx - cols[0] as f32) * sx,
            cy: (self.cy - rows[0] as f32) * sy,
        }
    }

    /// `(u, v)` of a camera-frame point, or `None` if it is not in front of the camera.
    pub(super) fn project(&self, p: Vector3<f32>) -> Option<(f32, f32)> {
        (p.z > 0.0).then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// Camera-frame direction through image point `(u, v)`, scaled to unit depth (z = 1),
    /// so that the point at ray parameter `t` has depth `t`.
    pub(super) fn ray(&self, u: f32, v: f32) -> Vector3<f32> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

/// Where the camera is and where it looks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct CameraPose {
    pub(super) position: Point3<f32>,
    /// Camera-to-world rotation: columns are image right, image down, optical axis.
    pub(super) rotation: Rotation3<f32>,
}

impl CameraPose {
    /// The pose of `position` with `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub(super) fn new(position: [f32; 3], [roll, pitch, yaw]: [f32; 3]) -> Self {
        Self {
            position: Point3::from(position),
            rotation: Rotation3::from_euler_angles(roll, pitch, yaw),
        }
    }

    /// A world point in the camera frame.
    pub(super) fn camera_point(&self, p: Point3<f32>) -> Vector3<f32> {
        self.rotation.inverse_transform_vector(&(p - self.position))
    }
}
