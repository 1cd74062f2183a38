//! The arm's collision geometry: one capsule per link, the cup on the flange link, and the
//! cup-tip contact sensor.

use super::{Aabb, to_pose};
use crate::config::{JOINTS, RobotConfig};
use crate::kinematics::{Chain, JointVector};
use nalgebra::Isometry3;
use rapier3d::math::{Pose, Vector};
use rapier3d::parry::shape::{Capsule, Cylinder};

/// World poses of the six link bodies and of the tool (cup tip) at one joint state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPoses {
    /// Link frames A1..A6 (A6 = flange).
    pub links: [Pose; JOINTS],
    /// Tool frame: cup tip, flange orientation.
    pub tool: Pose,
}

/// Link capsules in their link frames and the sensor at the cup tip.
#[derive(Debug, Clone)]
pub struct ArmGeometry {
    /// The capsule of each link, in its link frame.
    pub capsules: [Capsule; JOINTS],
    /// The contact sensor: a disc of the cup's radius just beyond the tip.
    pub sensor: Cylinder,
    /// Pose of the sensor in the tool frame (its axis along the tool axis).
    pub sensor_offset: Pose,
}

impl ArmGeometry {
    /// Link capsules span each link from its joint to the next joint; the flange link's
    /// capsule is the cup, from the flange to the tip.
    pub fn new(chain: &Chain, config: &RobotConfig) -> Self {
        let cup = config.tool.body_radius;
        let capsules = std::array::from_fn(|i| {
            let radius = config.joints[i].radius;
            if i == JOINTS - 1 {
                let length = config.tool.offset as f32;
                Capsule::new(
                    Vector::new(cup.min(length / 2.0), 0.0, 0.0),
                    Vector::new((length - cup).max(length / 2.0), 0.0, 0.0),
                    cup,
                )
            } else {
                let end = chain.child_offset(i);
                Capsule::new(
                    Vector::ZERO,
                    Vector::new(end.x as f32, end.y as f32, end.z as f32),
                    radius,
                )
            }
        });
        let depth = config.tool.sensor_depth;
        // Cylinders are along their local y axis: turn it onto the tool axis (+x).
        let sensor_offset = Pose::from_parts(
            Vector::new(depth / 2.0, 0.0, 0.0),
            rapier3d::math::Rot3::from_rotation_z(-std::f32::consts::FRAC_PI_2),
        );
        Self {
            capsules,
            sensor: Cylinder::new(depth / 2.0, cup),
            sensor_offset,
        }
    }

    /// Link and tool poses at joint angles `q`.
    pub fn poses(chain: &Chain, q: &JointVector) -> ArmPoses {
        Self::poses_of(chain, &chain.link_frames(q))
    }

    /// Link and tool poses of link frames from [`Chain::link_frames`].
    pub fn poses_of(chain: &Chain, frames: &[Isometry3<f64>; JOINTS]) -> ArmPoses {
        ArmPoses {
            links: frames.map(|f| to_pose(&f)),
            tool: to_pose(&chain.tool_from_flange(&frames[JOINTS - 1])),
        }
    }

    /// World boxes around the link capsules.
    pub fn aabbs(&self, poses: &ArmPoses) -> [Aabb; JOINTS] {
        std::array::from_fn(|i| {
            let c = &self.capsules[i];
            let pose = &poses.links[i];
            Aabb::of_capsule(
                pose.transform_point(c.segment.a),
                pose.transform_point(c.segment.b),
                c.radius,
            )
        })
    }

    /// World pose of the contact sensor when the tool is at `tool`.
    pub fn sensor_pose(&self, tool: &Pose) -> Pose {
        *tool * self.sensor_offset
    }
}
