//! The rigid-body world (rapier3d): floor, robot base, the parcels of the episode's scene
//! and the arm's links.

mod aabb;
mod arm;
mod grip;
mod held_filter;
pub(crate) mod layout;
mod scene;

pub use aabb::Aabb;
pub use arm::{ArmGeometry, ArmPoses};
pub use grip::{Grip, Hold};
pub use layout::{ParcelSpawn, SceneLayout};
pub use scene::{Parcel, PhysicsScene};

use nalgebra::Isometry3;
use rapier3d::math::{Pose, Rot3, Vector};

/// Converts a (double precision) kinematics frame into a rapier pose.
pub fn to_pose(frame: &Isometry3<f64>) -> Pose {
    let t = frame.translation.vector;
    let r = frame.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rot3::from_xyzw(r.i as f32, r.j as f32, r.k as f32, r.w as f32).normalize(),
    )
}
