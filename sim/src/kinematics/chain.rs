//! Forward kinematics of the serial chain (URDF-style joints, R = Rz Ry Rx).

use crate::config::{Axis, JOINTS, RobotConfig};
use nalgebra::{Isometry3, Matrix6, Point3, Translation3, Unit, UnitQuaternion, Vector3, Vector6};

/// Joint angles A1..A6 (rad).
pub type JointVector = Vector6<f64>;

#[derive(Debug, Clone)]
struct Joint {
    origin: Isometry3<f64>,
    axis: Unit<Vector3<f64>>,
    lower: f64,
    upper: f64,
    /// Radius of the child link's collision capsule (the cup's for the flange link).
    radius: f64,
}

/// The arm's kinematic chain from the base (at the world origin) to the cup tip.
#[derive(Debug, Clone)]
pub struct Chain {
    joints: [Joint; JOINTS],
    tool_offset: f64,
    home: JointVector,
}

impl Chain {
    /// Builds the chain of a validated robot config.
    pub fn new(config: &RobotConfig) -> Self {
        let joints = std::array::from_fn(|i| {
            let j = &config.joints[i];
            let [x, y, z] = j.origin_xyz;
            let [roll, pitch, yaw] = j.origin_rpy;
            Joint {
                // nalgebra's from_euler_angles(roll, pitch, yaw) is Rz(yaw) Ry(pitch) Rx(roll).
                origin: Isometry3::from_parts(
                    Translation3::new(x, y, z),
                    UnitQuaternion::from_euler_angles(roll, pitch, yaw),
                ),
                axis: match j.axis {
                    Axis::X => Vector3::x_axis(),
                    Axis::Y => Vector3::y_axis(),
                    Axis::Z => Vector3::z_axis(),
                },
                lower: j.lower,
                upper: j.upper,
                radius: f64::from(if i == JOINTS - 1 {
                    config.tool.body_radius
                } else {
                    j.radius
                }),
            }
        });
        let mut chain = Self {
            joints,
            tool_offset: config.tool.offset,
            home: JointVector::from(config.home),
        };
        chain.home = chain.clamp(&chain.home);
        chain
    }

    /// World frames of the six moving links (link i is moved by joint i).
    pub fn link_frames(&self, q: &JointVector) -> [Isometry3<f64>; JOINTS] {
        let mut frame = Isometry3::identity();
        std::array::from_fn(|i| {
            let joint = &self.joints[i];
            frame = frame * joint.origin * UnitQuaternion::from_axis_angle(&joint.axis, q[i]);
            frame
        })
    }

    /// The tool frame (cup tip, flange orientation) of link frames from [`Self::link_frames`].
    pub fn tool_from_flange(&self, flange: &Isometry3<f64>) -> Isometry3<f64> {
        flange * Translation3::new(self.tool_offset, 0.0, 0.0)
    }

    /// The tool frame at joint angles `q`.
    pub fn tool(&self, q: &JointVector) -> Isometry3<f64> {
        self.tool_from_flange(&self.link_frames(q)[JOINTS - 1])
    }

    /// The tool frame and the geometric Jacobian of the tool point: rows 0..3 map joint
    /// rates to the tip's linear velocity, rows 3..6 to the angular velocity.
    pub fn tool_jacobian(&self, q: &JointVector) -> (Isometry3<f64>, Matrix6<f64>) {
        let frames = self.link_frames(q);
        let tool = self.tool_from_flange(&frames[JOINTS - 1]);
        let tip = tool.translation.vector;
        let mut jacobian = Matrix6::zeros();
        for (i, frame) in frames.iter().enumerate() {
            let axis = frame.rotation * self.joints[i].axis.into_inner();
            let linear = axis.cross(&(tip - frame.translation.vector));
            jacobian.fixed_view_mut::<3, 1>(0, i).copy_from(&linear);
            jacobian.fixed_view_mut::<3, 1>(3, i).copy_from(&axis);
        }
        (tool, jacobian)
    }

    /// `q` with every joint clamped into its limits.
    pub fn clamp(&self, q: &JointVector) -> JointVector {
        JointVector::from_fn(|i, _| q[i].clamp(self.joints[i].lower, self.joints[i].upper))
    }

    /// The home configuration, clamped into the joint limits.
    pub fn home(&self) -> JointVector {
        self.home
    }

    /// The lowest point of the moving links' capsules at `q` above the floor (z), and which
    /// link (1 = A2 .. 5 = the flange with the cup) reaches it. The A1 link is the turret
    /// standing on the base and is left out.
    pub fn lowest_link(&self, q: &JointVector) -> (usize, f64) {
        self.lowest_link_of(&self.link_frames(q))
    }

    /// [`Self::lowest_link`] of link frames from [`Self::link_frames`].
    pub fn lowest_link_of(&self, frames: &[Isometry3<f64>; JOINTS]) -> (usize, f64) {
        (1..JOINTS)
            .map(|i| {
                let start = frames[i].translation.vector;
                let end = if i == JOINTS - 1 {
                    self.tool_from_flange(&frames[i]).translation.vector
                } else {
                    frames[i]
                        .transform_point(&Point3::from(self.child_offset(i)))
                        .coords
                };
                (i, start.z.min(end.z) - self.joints[i].radius)
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("the chain has moving links")
    }

    /// The joint origin offsets of the child links, in each link's own frame: link i spans
    /// from its origin to `child_offset(i)` (the next joint's origin; zero for the flange).
    pub fn child_offset(&self, link: usize) -> Vector3<f64> {
        self.joints
            .get(link + 1)
            .map_or(Vector3::zeros(), |j| j.origin.translation.vector)
    }
}
