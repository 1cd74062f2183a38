//! Keeps the held parcel from colliding with its own arm.

use rapier3d::prelude::*;

/// A contact filter on the arm's colliders: no contact between the arm's links and the
/// held parcel (the planner does not plan around it; the grip would be knocked off by a
/// self-collision; the cup itself is already kept off by the grip joint). Every other arm
/// contact is solved as usual.
///
/// Trap: the same effect through the held parcel's collision groups costs a lot of speed.
/// Changing a collider's groups makes rapier rebuild its pairs, which wakes the
/// neighbouring columns at each grasp (a column gap away) and merges them into the held
/// parcel's island: 2-4 columns stay awake per pick instead of one.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct HeldFilter {
    /// The held parcel's body.
    pub held: Option<RigidBodyHandle>,
}

impl HeldFilter {
    /// The hooks an arm collider needs for this filter to see its pairs.
    pub const ARM_HOOKS: ActiveHooks = ActiveHooks::FILTER_CONTACT_PAIRS;
}

impl PhysicsHooks for HeldFilter {
    fn filter_contact_pair(&self, pair: &PairFilterContext) -> Option<SolverFlags> {
        let held = self.held?;
        let touches_held = pair.rigid_body1 == Some(held) || pair.rigid_body2 == Some(held);
        (!touches_held).then(SolverFlags::default)
    }
}
