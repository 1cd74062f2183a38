//! Executing one motion: the PD controller tracks a joint trajectory while the physics
//! scene is stepped wherever the arm is near a parcel or the scene is still moving.
//!
//! Far from every parcel in a resting scene nothing can happen, so the controller runs on
//! its own and the arm's bodies are moved in one jump when physics is needed again. A
//! conservative bound on how far any arm point travelled (per controller substep, each
//! link's displacement plus its rotation times its extent) decides when the distance to
//! the parcels must be measured again; a tick is
//! simulated when the arm may have come within the planner's clearance during it.

use super::Robot;
use crate::config::JOINTS;
use crate::control::JointTrajectory;
use crate::kinematics::{IkError, JointVector, ToolOrientation};
use crate::physics::{Aabb, ArmGeometry, ArmPoses, PhysicsScene};
use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d::math::Pose;
use rapier3d::parry::query::distance;
use rapier3d::parry::shape::Shape;

/// How a motion ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionEnd {
    /// The goal was reached.
    Done,
    /// A guarded motion stopped because the cup's sensor touched this parcel.
    Contact(u32),
}

/// Why a motion could not be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MotionError {
    /// A waypoint has no joint solution.
    #[error("waypoint unreachable: {0}")]
    Unreachable(#[from] IkError),
    /// The controller did not settle at the goal in time.
    #[error("motion timed out after {0:.2} s")]
    Timeout(f64),
}

/// What a guarded motion watches for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Guard {
    /// Nothing: run to the goal.
    None,
    /// The cup's contact sensor touching a free parcel.
    Sensor,
    /// The held parcel touching the floor or another parcel.
    Held,
}

impl Robot {
    /// Joint-space motion to `goal`.
    pub(super) fn transit(
        &mut self,
        scene: &mut PhysicsScene,
        goal: JointVector,
    ) -> Result<MotionEnd, MotionError> {
        let from = self.chain.tool(&self.state.q).translation.vector;
        let to = self.chain.tool(&goal).translation.vector;
        let trajectory = JointTrajectory::new(
            vec![self.state.q, goal],
            self.controller.max_joint_speed,
            self.controller.max_acceleration,
            (to - from).norm(),
            self.controller.tool_speed,
        );
        self.run(scene, &trajectory, Guard::None)
    }

    /// Joint-space motion to the tool pose (`position`, `orientation`).
    pub(super) fn transit_to(
        &mut self,
        scene: &mut PhysicsScene,
        position: Point3<f64>,
        orientation: ToolOrientation,
    ) -> Result<MotionEnd, MotionError> {
        let q = self.state.q;
        let goal = self.solve(position, orientation, &q)?;
        self.transit(scene, goal)
    }

    /// Straight tool motion from the current tool position by `delta`, at `speed`. With
    /// `truncate`, a path leaving the reachable space is cut at its last reachable point.
    pub(super) fn line(
        &mut self,
        scene: &mut PhysicsScene,
        delta: Vector3<f64>,
        orientation: ToolOrientation,
        speed: f64,
        guard: Guard,
        truncate: bool,
    ) -> Result<MotionEnd, MotionError> {
        let timer = std::time::Instant::now();
        let path = self.solve_line(&self.state.q, delta, orientation, truncate);
        self.ik_time += timer.elapsed();
        let (points, reached) = path?;
        let trajectory = JointTrajectory::new(
            points,
            self.controller.max_joint_speed,
            self.controller.max_acceleration,
            reached,
            speed,
        );
        self.run(scene, &trajectory, guard)
    }

    /// Joint points along the straight tool path from the tool at `from` by `delta`, each
    /// solved from the one before, and the length of the path they cover. With
    /// `truncate`, a path leaving the reachable space is cut at its last reachable point.
    pub(super) fn solve_line(
        &self,
        from: &JointVector,
        delta: Vector3<f64>,
        orientation: ToolOrientation,
        truncate: bool,
    ) -> Result<(Vec<JointVector>, f64), IkError> {
        let start = Point3::from(self.chain.tool(from).translation.vector);
        let length = delta.norm();
        let pieces = (length / self.ik_config.path_step).ceil().max(1.0) as usize;
        let mut points = vec![*from];
        let mut reached = 0.0;
        for i in 1..=pieces {
            let fraction = i as f64 / pieces as f64;
            let target = orientation.pose(start + delta * fraction);
            let seed = *points.last().expect("starts with the current state");
            match self.ik.solve_from(&self.chain, &target, &seed) {
                Ok(q) => {
                    points.push(q);
                    reached = length * fraction;
                }
                Err(error) if !truncate || points.len() == 1 => return Err(error),
                Err(_) => {
                    // Cut the path where it leaves the reachable space, to within 1/16
                    // of a piece, not at the last whole piece.
                    let (mut inside, mut outside) = (reached / length, fraction);
                    for _ in 0..4 {
                        let middle = (inside + outside) / 2.0;
                        let target = orientation.pose(start + delta * middle);
                        let seed = *points.last().expect("starts with the current state");
                        match self.ik.solve_from(&self.chain, &target, &seed) {
                            Ok(q) => {
                                points.push(q);
                                inside = middle;
                            }
                            Err(_) => outside = middle,
                        }
                    }
                    reached = length * inside;
                    break;
                }
            }
        }
        Ok((points, reached))
    }

    /// Tracks `trajectory` with the PD controller, stepping physics where needed.
    fn run(
        &mut self,
        scene: &mut PhysicsScene,
        trajectory: &JointTrajectory,
        guard: Guard,
    ) -> Result<MotionEnd, MotionError> {
        let c = &self.controller;
        let substeps = c.substeps;
        let h = f64::from(scene.dt()) / substeps as f64;
        let timeout = trajectory.duration() * c.timeout_factor + c.timeout_slack;
        let clearance = self.planner.clearance as f32;
        let horizon = 2.0 * clearance;
        let mut t = 0.0;
        // Link frames at the current joint state, carried from tick to tick.
        let mut frames = self.chain.link_frames(&self.state.q);
        let mut poses = ArmGeometry::poses_of(&self.chain, &frames);
        // The arm-to-parcel distance at the last measurement, and how far any arm point
        // may have travelled since.
        let mut measured = self.gap(scene, &poses, horizon);
        let mut travelled = 0.0f32;
        loop {
            let awake = scene.any_awake();
            if awake {
                // Parcels move too: the old measurement says nothing.
                measured = self.gap(scene, &poses, horizon);
                travelled = 0.0;
            }
            let start = poses;
            let start_bound = measured - travelled;
            let mut tick_travel = 0.0f32;
            let mut contact = None;
            for _ in 0..substeps {
                let reference = trajectory.sample(t);
                self.pd.step(&self.chain, &mut self.state, &reference, h);
                t += h;
                let next = self.chain.link_frames(&self.state.q);
                tick_travel += self.travel_bound(&frames, &next);
                frames = next;
                if guard != Guard::None && start_bound - tick_travel < clearance {
                    contact = self.guard_triggered(scene, guard, &frames);
                    if contact.is_some() {
                        break;
                    }
                }
            }
            poses = ArmGeometry::poses_of(&self.chain, &frames);
            travelled += tick_travel;
            // A point that travels L from distance d0 to d1 never comes closer than (d0 + d1 - L) / 2.
            let mut near = measured - travelled < clearance;
            if near {
                let end_gap = self.gap(scene, &poses, horizon);
                near = (start_bound + end_gap - tick_travel) / 2.0 < clearance;
                measured = end_gap;
                travelled = 0.0;
            }
            self.log.lowest(self.chain.lowest_link_of(&frames).1);
            if near || awake {
                scene.step_with_arm(&start, &poses);
                self.log.touch(scene.link_contacts());
            } else {
                scene.arm_moved_unseen(&poses);
            }
            if let Some(end) = contact {
                self.clock += t;
                return Ok(end);
            }
            let goal_error = (trajectory.goal() - self.state.q).amax();
            if t >= trajectory.duration()
                && goal_error <= c.settle_tolerance
                && self.state.qd.amax() <= c.settle_speed
            {
                self.clock += t;
                return Ok(MotionEnd::Done);
            }
            if t > timeout {
                self.clock += t;
                return Err(MotionError::Timeout(t));
            }
        }
    }

    /// Upper bound on how far any arm point (or the held parcel) moves between the link
    /// frames `from` and `to`: a rigid link's point at distance r from its origin moves at
    /// most the origin's displacement plus r times the rotation angle.
    fn travel_bound(&self, from: &[Isometry3<f64>; JOINTS], to: &[Isometry3<f64>; JOINTS]) -> f32 {
        from.iter()
            .zip(to)
            .zip(&self.extent)
            .map(|((a, b), extent)| {
                let shift = (b.translation.vector - a.translation.vector).norm();
                shift + b.rotation.angle_to(&a.rotation) * extent
            })
            .fold(0.0, f64::max) as f32
    }

    /// Distance between the arm (with the held parcel) and the nearest free parcel, exact
    /// for pairs whose boxes are closer than `horizon` and a lower bound otherwise.
    fn gap(&self, scene: &PhysicsScene, poses: &ArmPoses, horizon: f32) -> f32 {
        let parcels = scene.free_parcel_poses();
        let held = scene.held_shape(&poses.tool);
        let mut arm: Vec<(Pose, &dyn Shape, Aabb)> = self
            .geometry
            .capsules
            .iter()
            .zip(self.geometry.aabbs(poses))
            .zip(&poses.links)
            .map(|((shape, aabb), pose)| (*pose, shape as &dyn Shape, aabb))
            .collect();
        if let Some((pose, shape)) = &held {
            arm.push((*pose, shape, Aabb::of_cuboid(pose, shape.half_extents)));
        }
        let mut nearest = f32::INFINITY;
        for (parcel_pose, cube, parcel_box) in &parcels {
            for (pose, shape, aabb) in &arm {
                let bound = aabb.gap(parcel_box);
                if bound >= horizon.min(nearest) {
                    nearest = nearest.min(bound);
                    continue;
                }
                let exact = distance(pose, *shape, parcel_pose, cube).map_or(bound, |d| d.distance);
                nearest = nearest.min(exact);
            }
        }
        nearest
    }

    /// Whether the guard of a guarded motion fires at the current state, whose link
    /// frames are `frames`.
    fn guard_triggered(
        &self,
        scene: &PhysicsScene,
        guard: Guard,
        frames: &[Isometry3<f64>; JOINTS],
    ) -> Option<MotionEnd> {
        let tool = ArmGeometry::poses_of(&self.chain, frames).tool;
        match guard {
            Guard::None => None,
            Guard::Sensor => scene
                .sensed_parcel(&self.geometry.sensor_pose(&tool), &self.geometry.sensor)
                .map(MotionEnd::Contact),
            Guard::Held => {
                let held = scene.held_aabb(&tool)?;
                let touches =
                    held.min.z <= 0.0 || scene.free_aabbs().iter().any(|p| p.gap(&held) <= 1e-3);
                touches.then_some(MotionEnd::Done)
            }
        }
    }
}
