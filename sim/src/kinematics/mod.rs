//! Arm kinematics: forward kinematics of the KR70 chain and inverse kinematics of tool poses.
//!
//! Tool axis: with all joints at zero or at home, the A6 axis and the last link offset both
//! lie along the flange frame's +x (A6 rotates about x, and the flange origin sits
//! 0.13479 m along x of the A5 frame). The cup therefore points along flange +x and its tip
//! is `tool.offset` beyond the flange on that axis; the tool frame is the flange frame moved
//! there. The side orientation (euler (0, 0, 0)) aligns the tool frame with the world, so the
//! tool axis is world +x; the down orientation (euler (0, pi/2, 0)) turns +x onto -z.

mod chain;
mod ik;

pub use chain::{Chain, JointVector};
pub use ik::{IkError, IkSolver};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// The tool orientations the planner uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToolOrientation {
    /// Tool axis along world +x, pitched down by `pitch` (rad, a rotation about world y):
    /// picking a parcel from its front face.
    Side {
        /// Downward tilt of the tool axis from the horizontal (rad); 0 is the paper's side
        /// orientation, euler (0, 0, 0).
        pitch: f64,
    },
    /// Tool axis along world -z: a top pick, and placing a parcel on the conveyor.
    Down,
    /// Tool axis along `axis` (a unit vector in the world), turned from the side
    /// orientation by the shortest rotation: a pick along a surface normal.
    Along {
        /// The tool axis.
        axis: Vector3<f64>,
    },
}

impl ToolOrientation {
    /// The paper's side orientation: the tool axis horizontal, along world +x.
    pub const SIDE: Self = Self::Side { pitch: 0.0 };

    /// The tool frame rotation in the world.
    pub fn rotation(self) -> UnitQuaternion<f64> {
        match self {
            Self::Side { pitch } => UnitQuaternion::from_euler_angles(0.0, pitch, 0.0),
            Self::Down => UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
            // Straight back (-x) has no shortest rotation: turned about z.
            Self::Along { axis } => UnitQuaternion::rotation_between(&Vector3::x(), &axis)
                .unwrap_or_else(|| {
                    UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::PI)
                }),
        }
    }

    /// The tool frame at `position` with this orientation.
    pub fn pose(self, position: Point3<f64>) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(position.coords), self.rotation())
    }

    /// The tool axis direction in the world.
    pub fn axis(self) -> Vector3<f64> {
        self.rotation() * Vector3::x()
    }
}
