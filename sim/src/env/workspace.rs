//! The robot workspace W_I.

use crate::config::WorkspaceConfig;
use crate::physics::Aabb;
use rapier3d::math::Vector;

/// The box W_I: pick points inside it are safe; parcels whose box lies entirely outside
/// it have left the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Workspace {
    min: Vector,
    max: Vector,
}

impl Workspace {
    /// The configured box.
    pub fn new(config: &WorkspaceConfig) -> Self {
        Self {
            min: Vector::from(config.min),
            max: Vector::from(config.max),
        }
    }

    /// Whether `p` lies inside (boundary included); false for non-finite points.
    pub fn contains(&self, p: [f32; 3]) -> bool {
        let p = Vector::from(p);
        p.is_finite() && p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// Whether a parcel's box no longer touches W_I.
    pub fn excludes(&self, aabb: &Aabb) -> bool {
        aabb.entirely_outside(self.min, self.max)
    }
}
