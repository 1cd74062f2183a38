//! The rapier world of one episode and the operations the planner and the episode need.

use super::held_filter::HeldFilter;
use super::{Aabb, ArmGeometry, ArmPoses, Grip, Hold, SceneLayout};
use crate::camera::{Look, SceneBox};
use crate::config::{JOINTS, SceneConfig};
use rapier3d::math::{Pose, Rot3, Vector};
use rapier3d::parry::query::{ShapeCastOptions, cast_shapes, intersection_test};
use rapier3d::parry::shape::{Cuboid, Shape};
use rapier3d::prelude::*;

/// Floor slab half extents (m): the floor is the top face, z = 0.
const FLOOR_HALF: [f32; 3] = [50.0, 50.0, 0.5];

/// A parcel still in the scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Parcel {
    /// Creation index (see [`super::ParcelSpawn::id`]); also its segmentation id.
    pub id: u32,
    /// Colour and markings.
    pub look: Look,
    /// Half edge lengths along its body axes (m).
    pub half: Vector,
    handle: RigidBodyHandle,
}

#[derive(Debug, Clone)]
struct Held {
    id: u32,
    /// Parcel pose in the tool frame.
    offset: Pose,
    joint: ImpulseJointHandle,
    /// The cups that sealed.
    hold: Hold,
}

/// Floor, robot base, parcels and the kinematic arm links in one rapier world.
pub struct PhysicsScene {
    world: PhysicsWorld,
    parcels: Vec<Parcel>,
    arm: [RigidBodyHandle; JOINTS],
    arm_colliders: [ColliderHandle; JOINTS],
    /// Whether rapier's arm bodies stand where the arm last was commanded.
    arm_synced: bool,
    held: Option<Held>,
    /// Drops the contacts between the arm and the held parcel.
    held_filter: HeldFilter,
    grip: Grip,
    /// Soft-CCD prediction distance of the free parcels.
    soft_ccd: f32,
    settle_timeout: f32,
    steps: u64,
}

impl Clone for PhysicsScene {
    /// A copy to try actions on (the search oracle's): the same bodies, colliders, joints,
    /// contacts and islands, with fresh pipelines (workspaces that hold no state between
    /// steps).
    fn clone(&self) -> Self {
        let w = &self.world;
        let world = PhysicsWorld {
            gravity: w.gravity,
            integration_parameters: w.integration_parameters,
            physics_pipeline: PhysicsPipeline::new(),
            collision_pipeline: CollisionPipeline::new(),
            islands: w.islands.clone(),
            broad_phase: w.broad_phase.clone(),
            narrow_phase: w.narrow_phase.clone(),
            bodies: w.bodies.clone(),
            colliders: w.colliders.clone(),
            impulse_joints: w.impulse_joints.clone(),
            multibody_joints: w.multibody_joints.clone(),
            soft_bodies: w.soft_bodies.clone(),
            ccd_solver: CCDSolver::new(),
        };
        Self {
            world,
            parcels: self.parcels.clone(),
            arm: self.arm,
            arm_colliders: self.arm_colliders,
            arm_synced: self.arm_synced,
            held: self.held.clone(),
            held_filter: self.held_filter,
            grip: self.grip.clone(),
            soft_ccd: self.soft_ccd,
            settle_timeout: self.settle_timeout,
            steps: self.steps,
        }
    }
}

impl PhysicsScene {
    /// Builds the world: floor, robot base, the parcels of `layout`, the arm at `arm` (at
    /// rest).
    pub fn new(
        config: &SceneConfig,
        layout: &SceneLayout,
        geometry: &ArmGeometry,
        grip: Grip,
        base: (f32, f32),
        arm: &ArmPoses,
    ) -> Self {
        let ph = &config.physics;
        let mut world = PhysicsWorld {
            gravity: Vector::new(0.0, 0.0, ph.gravity),
            ..PhysicsWorld::default()
        };
        let params = &mut world.integration_parameters;
        params.dt = ph.dt;
        params.num_solver_iterations = ph.solver_iterations;
        params.contact_softness =
            SpringCoefficients::new(ph.contact_frequency, ph.contact_damping_ratio);
        params.static_contact_softness =
            SpringCoefficients::new(ph.static_contact_frequency, ph.contact_damping_ratio);
        params.contact_recycling = ph.contact_recycling;
        params.normalized_prediction_distance = ph.prediction_distance;

        let [fx, fy, fz] = FLOOR_HALF;
        world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -fz)),
            ColliderBuilder::cuboid(fx, fy, fz).friction(config.floor.friction),
        );
        let (base_radius, base_height) = base;
        world.insert(
            RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, base_height / 2.0)),
            ColliderBuilder::cylinder(base_height / 2.0, base_radius).rotation(Vector::new(
                std::f32::consts::FRAC_PI_2,
                0.0,
                0.0,
            )),
        );

        let p = &config.parcel;
        let parcels = layout
            .parcels
            .iter()
            .map(|spawn| {
                let [qx, qy, qz, qw] = spawn.rotation;
                let pose = Pose::from_parts(
                    Vector::from(spawn.center),
                    Rot3::from_xyzw(qx, qy, qz, qw).normalize(),
                );
                let half = Vector::from(spawn.half_extents);
                let (handle, _) = world.insert(
                    RigidBodyBuilder::dynamic()
                        .pose(pose)
                        .soft_ccd_prediction(ph.soft_ccd_prediction),
                    ColliderBuilder::cuboid(half.x, half.y, half.z)
                        .mass(spawn.mass)
                        .friction(p.friction)
                        .restitution(p.restitution),
                );
                world.bodies[handle].activation_mut().time_until_sleep = ph.time_until_sleep;
                Parcel {
                    id: spawn.id,
                    look: spawn.look,
                    half,
                    handle,
                }
            })
            .collect();

        let arm_handles: [(RigidBodyHandle, ColliderHandle); JOINTS] = std::array::from_fn(|i| {
            let c = &geometry.capsules[i];
            world.insert(
                RigidBodyBuilder::fixed().pose(arm.links[i]),
                ColliderBuilder::capsule_from_endpoints(c.segment.a, c.segment.b, c.radius)
                    .active_hooks(HeldFilter::ARM_HOOKS),
            )
        });
        Self {
            world,
            parcels,
            arm: arm_handles.map(|h| h.0),
            arm_colliders: arm_handles.map(|h| h.1),
            arm_synced: true,
            held: None,
            held_filter: HeldFilter::default(),
            grip,
            soft_ccd: ph.soft_ccd_prediction,
            settle_timeout: ph.settle_timeout,
            steps: 0,
        }
    }

    /// The parcels still in the scene, in creation order (the held one included).
    pub fn parcels(&self) -> &[Parcel] {
        &self.parcels
    }

    /// Physics steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Physics time step (s).
    pub fn dt(&self) -> f32 {
        self.world.integration_parameters.dt
    }

    /// Pose of a parcel in the scene.
    pub fn pose(&self, parcel: &Parcel) -> Pose {
        *self.world.bodies[parcel.handle].position()
    }

    /// Centre of the parcel with creation index `id`, if it is still in the scene.
    pub fn center(&self, id: u32) -> Option<Vector> {
        self.find(id)
            .map(|i| self.pose(&self.parcels[i]).translation)
    }

    fn find(&self, id: u32) -> Option<usize> {
        self.parcels.iter().position(|p| p.id == id)
    }

    /// Box around a parcel.
    pub fn aabb(&self, parcel: &Parcel) -> Aabb {
        Aabb::of_cuboid(&self.pose(parcel), parcel.half)
    }

    /// Takes a parcel out of the world (picked, conveyed, or fallen out of the workspace).
    pub fn remove(&mut self, id: u32) {
        if let Some(i) = self.find(id) {
            let parcel = self.parcels.remove(i);
            self.world.remove_body(parcel.handle);
            if self.held.as_ref().is_some_and(|h| h.id == id) {
                self.held = None;
                self.held_filter.held = None;
            }
        }
    }

    /// Moves a parcel (upright) to `center` and wakes it: for scenarios and tests.
    pub fn place(&mut self, id: u32, center: Vector) -> bool {
        let Some(i) = self.find(id) else {
            return false;
        };
        let body = &mut self.world.bodies[self.parcels[i].handle];
        body.set_position(Pose::from_translation(center), true);
        body.set_linvel(Vector::ZERO, true);
        body.set_angvel(Vector::ZERO, true);
        true
    }

    /// Advances the world by one physics step.
    pub fn step(&mut self) {
        self.world.step_with_events(&self.held_filter, &());
        self.steps += 1;
    }

    /// Whether any free parcel is still awake (moving or not yet asleep).
    pub fn any_awake(&self) -> bool {
        self.free_parcels()
            .any(|p| !self.world.bodies[p.handle].is_sleeping())
    }

    /// Steps until every free parcel sleeps or the settle timeout passes; returns the steps.
    pub fn settle(&mut self) -> u64 {
        let limit = (self.settle_timeout / self.dt()).ceil() as u64;
        let mut steps = 0;
        while steps < limit && self.any_awake() {
            self.step();
            steps += 1;
        }
        steps
    }

    /// Parcels not held by the gripper.
    fn free_parcels(&self) -> impl Iterator<Item = &Parcel> {
        let held = self.held.as_ref().map(|h| h.id);
        self.parcels.iter().filter(move |p| Some(p.id) != held)
    }

    /// Boxes of the free parcels.
    pub fn free_aabbs(&self) -> Vec<Aabb> {
        self.free_parcels().map(|p| self.aabb(p)).collect()
    }

    /// Poses, shapes and boxes of the free parcels.
    pub fn free_parcel_poses(&self) -> Vec<(Pose, Cuboid, Aabb)> {
        self.free_parcels()
            .map(|p| (self.pose(p), Cuboid::new(p.half), self.aabb(p)))
            .collect()
    }

    /// The free parcel whose box lies nearest to `point`, within `tolerance`, and its box:
    /// the parcel "under" a pick point.
    pub fn parcel_at(&self, point: Vector, tolerance: f32) -> Option<(u32, Aabb)> {
        let dist = |b: &Aabb| {
            (b.min - point)
                .max(point - b.max)
                .max(Vector::ZERO)
                .length()
        };
        self.free_parcels()
            .map(|p| (p.id, self.aabb(p)))
            .filter(|(_, b)| dist(b) <= tolerance)
            .min_by(|a, b| dist(&a.1).total_cmp(&dist(&b.1)))
    }

    /// Boxes of the free parcels other than `except`.
    pub fn free_aabbs_except(&self, except: Option<u32>) -> Vec<Aabb> {
        self.free_parcels()
            .filter(|p| Some(p.id) != except)
            .map(|p| self.aabb(p))
            .collect()
    }

    /// The held parcel's id.
    pub fn held(&self) -> Option<u32> {
        self.held.as_ref().map(|h| h.id)
    }

    /// Box around the held parcel when the tool is at `tool`.
    pub fn held_aabb(&self, tool: &Pose) -> Option<Aabb> {
        let (pose, shape) = self.held_shape(tool)?;
        Some(Aabb::of_cuboid(&pose, shape.half_extents))
    }

    /// Pose and shape of the held parcel when the tool is at `tool`.
    pub fn held_shape(&self, tool: &Pose) -> Option<(Pose, Cuboid)> {
        let held = self.held.as_ref()?;
        let parcel = &self.parcels[self.find(held.id)?];
        Some((*tool * held.offset, Cuboid::new(parcel.half)))
    }

    /// Pose of the held parcel when the tool is at `tool`.
    pub fn held_pose(&self, tool: &Pose) -> Option<Pose> {
        self.held.as_ref().map(|h| *tool * h.offset)
    }

    /// Suction on: the cups of the tool at `arm` that seal on parcel `id` hold it through
    /// the force-limited grip joint; it stays a dynamic body. Returns the cups that
    /// sealed; with none the parcel is not held.
    pub fn attach(&mut self, id: u32, arm: &ArmPoses) -> Hold {
        let Some(i) = self.find(id) else {
            return Hold::default();
        };
        if !self.arm_synced {
            self.teleport_arm(arm);
        }
        let handle = self.parcels[i].handle;
        let parcel = *self.world.bodies[handle].position();
        let hold = self.grip.seal(&arm.tool, &parcel, self.parcels[i].half);
        if hold.is_empty() {
            return hold;
        }
        let cup = self.arm[JOINTS - 1];
        let frame = arm.links[JOINTS - 1].inverse() * parcel;
        let joint =
            self.world
                .impulse_joints
                .insert(cup, handle, self.grip.joint(&hold, frame), true);
        self.set_free(handle, false);
        let offset = arm.tool.inverse() * parcel;
        self.held = Some(Held {
            id,
            offset,
            joint,
            hold: hold.clone(),
        });
        hold
    }

    /// The cups that would seal on parcel `id` as it lies now, the tool at `tool` (a
    /// preview: nothing moves); None for a parcel not in the scene.
    pub fn seal_preview(&self, id: u32, tool: &Pose) -> Option<Hold> {
        let parcel = &self.parcels[self.find(id)?];
        let pose = self.world.bodies[parcel.handle].position();
        Some(self.grip.seal(tool, pose, parcel.half))
    }

    /// The episode's tool.
    pub fn grip(&self) -> &Grip {
        &self.grip
    }

    /// Suction off: the held parcel becomes a free body again.
    pub fn release(&mut self) -> Option<u32> {
        let held = self.held.take()?;
        self.world.impulse_joints.remove(held.joint, true);
        if let Some(i) = self.find(held.id) {
            self.set_free(self.parcels[i].handle, true);
        }
        Some(held.id)
    }

    /// Whether the parcel body `parcel` is free (collides with the arm's links and has
    /// soft CCD) or held (neither: it moves with the cup at a controlled speed, and soft
    /// CCD's predicted contacts with the neighbours it slides past would wake them).
    fn set_free(&mut self, parcel: RigidBodyHandle, free: bool) {
        self.held_filter.held = (!free).then_some(parcel);
        let ccd = if free { self.soft_ccd } else { 0.0 };
        self.world.bodies[parcel].set_soft_ccd_prediction(ccd);
    }

    /// Whether the held parcel still sits where the cup at `tool` holds it (within the
    /// grip's slip); once it does not, the suction is lost and the parcel is let go.
    fn check_grip(&mut self, tool: &Pose) {
        let Some(held) = &self.held else { return };
        let Some(i) = self.find(held.id) else { return };
        let now = self.world.bodies[self.parcels[i].handle]
            .position()
            .translation;
        let target = (*tool * held.offset).translation;
        if now.distance(target) > self.grip.slip || self.weight_load(tool) > 1.0 {
            self.release();
        }
    }

    /// How much of the hold the held parcel's weight uses with the tool at `tool` (see
    /// [`Hold::load`]); 0 with nothing held.
    fn weight_load(&self, tool: &Pose) -> f32 {
        let Some(held) = &self.held else { return 0.0 };
        let Some(i) = self.find(held.id) else {
            return 0.0;
        };
        let body = &self.world.bodies[self.parcels[i].handle];
        let weight = tool.rotation.inverse() * (self.world.gravity * body.mass());
        held.hold.load(weight, held.offset.translation)
    }

    /// Arm links become kinematic: they may move and push parcels.
    pub fn start_arm(&mut self) {
        for handle in self.arm {
            self.world.bodies[handle].set_body_type(RigidBodyType::KinematicPositionBased, true);
        }
    }

    /// The arm stops at `poses` and becomes fixed, so that it lets the scene fall asleep.
    pub fn stop_arm(&mut self, poses: &ArmPoses) {
        self.teleport_arm(poses);
        for handle in self.arm {
            self.world.bodies[handle].set_body_type(RigidBodyType::Fixed, false);
        }
    }

    /// Puts the arm (and the held parcel) at `poses` at once, without velocity.
    pub fn teleport_arm(&mut self, poses: &ArmPoses) {
        for (handle, pose) in self.arm.iter().zip(&poses.links) {
            self.world.bodies[*handle].set_position(*pose, false);
        }
        if let Some(held) = &self.held
            && let Some(i) = self.find(held.id)
        {
            let pose = poses.tool * held.offset;
            let body = &mut self.world.bodies[self.parcels[i].handle];
            body.set_position(pose, false);
            body.set_linvel(Vector::ZERO, false);
            body.set_angvel(Vector::ZERO, false);
        }
        self.arm_synced = true;
    }

    /// Marks that the arm moved on to `poses` without the world being told (no physics
    /// was needed). The held parcel's weight still counts against the grip: it is let go
    /// when its static load exceeds what the sealed cups hold.
    pub fn arm_moved_unseen(&mut self, poses: &ArmPoses) {
        self.arm_synced = false;
        if self.weight_load(&poses.tool) > 1.0 {
            self.teleport_arm(poses);
            self.release();
        }
    }

    /// Steps the world while the arm moves from `from` (where it was at the step's start)
    /// to `to`, so that the links push what they touch and the grip carries (or drops)
    /// the held parcel.
    pub fn step_with_arm(&mut self, from: &ArmPoses, to: &ArmPoses) {
        if !self.arm_synced {
            self.teleport_arm(from);
            // The held parcel moves on with the cup, as it did while nothing was simulated.
            if let Some(held) = &self.held
                && let Some(i) = self.find(held.id)
            {
                let (a, b) = (from.tool * held.offset, to.tool * held.offset);
                let inv_dt = 1.0 / self.dt();
                let body = &mut self.world.bodies[self.parcels[i].handle];
                body.set_linvel((b.translation - a.translation) * inv_dt, false);
                body.set_angvel(
                    (b.rotation * a.rotation.inverse()).to_scaled_axis() * inv_dt,
                    false,
                );
            }
        }
        for (handle, pose) in self.arm.iter().zip(&to.links) {
            self.world.bodies[*handle].set_next_kinematic_position(*pose);
        }
        self.step();
        self.check_grip(&to.tool);
    }

    /// The free parcels that the arm's links A1..A5 (not the cup, whose touch is the
    /// pick) are in contact with after the last step.
    pub fn link_contacts(&self) -> Vec<u32> {
        let touching = |c: ColliderHandle| {
            self.world
                .contact_pairs_with(c)
                .filter(|pair| pair.has_any_active_contact())
                .map(move |pair| {
                    if pair.collider1 == c {
                        pair.collider2
                    } else {
                        pair.collider1
                    }
                })
        };
        let bodies: Vec<RigidBodyHandle> = self.arm_colliders[..JOINTS - 1]
            .iter()
            .flat_map(|&c| touching(c))
            .filter_map(|other| self.world.colliders.get(other)?.parent())
            .collect();
        self.free_parcels()
            .filter(|p| bodies.contains(&p.handle))
            .map(|p| p.id)
            .collect()
    }

    /// The free parcel the cup's contact sensor at `sensor` touches, if any (the nearest).
    pub fn sensed_parcel(&self, sensor: &Pose, shape: &dyn Shape) -> Option<u32> {
        self.free_parcels()
            .filter(|p| {
                intersection_test(sensor, shape, &self.pose(p), &Cuboid::new(p.half))
                    .is_ok_and(|hit| hit.intersecting)
            })
            .min_by(|a, b| {
                let da = self.pose(a).translation.distance(sensor.translation);
                let db = self.pose(b).translation.distance(sensor.translation);
                da.total_cmp(&db)
            })
            .map(|p| p.id)
    }

    /// How far the sensor at `sensor` can travel along `direction` (unit) before it touches
    /// a free parcel, up to `max_distance`.
    pub fn sensor_clearance(
        &self,
        sensor: &Pose,
        shape: &dyn Shape,
        direction: Vector,
        max_distance: f32,
    ) -> Option<f32> {
        let options = ShapeCastOptions::with_max_time_of_impact(max_distance);
        self.free_parcels()
            .filter_map(|p| {
                cast_shapes(
                    sensor,
                    direction,
                    shape,
                    &self.pose(p),
                    Vector::ZERO,
                    &Cuboid::new(p.half),
                    options,
                )
                .ok()
                .flatten()
                .map(|hit| hit.time_of_impact)
            })
            .min_by(f32::total_cmp)
    }

    /// The parcels as boxes for the camera (the held one included).
    pub fn scene_boxes(&self) -> Vec<SceneBox> {
        self.parcels
            .iter()
            .map(|p| {
                let pose = self.pose(p);
                let (t, r) = (pose.translation, pose.rotation);
                SceneBox {
                    center: nalgebra::Point3::new(t.x, t.y, t.z),
                    rotation: nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
                        r.w, r.x, r.y, r.z,
                    )),
                    half_extents: nalgebra::Vector3::new(p.half.x, p.half.y, p.half.z),
                    look: p.look,
                    id: p.id,
                }
            })
            .collect()
    }
}
