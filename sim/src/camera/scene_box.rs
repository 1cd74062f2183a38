//! What the camera sees: oriented boxes on the floor.

use super::look::Look;
use nalgebra::{Point3, UnitQuaternion, Vector3};

/// One oriented box of the scene (a parcel, or any other box the caller wants drawn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneBox {
    /// Centre in the world frame, metres.
    pub center: Point3<f32>,
    /// Box-to-world rotation.
    pub rotation: UnitQuaternion<f32>,
    /// Half edge lengths along the box's own axes, metres (positive).
    pub half_extents: Vector3<f32>,
    /// Surface colour and markings, each channel 0..1; shading scales them.
    pub look: Look,
    /// Written to [`Frame::segmentation`](super::Frame::segmentation) where the box is seen
    /// (ids above `i32::MAX` appear as `i32::MAX`).
    pub id: u32,
}
