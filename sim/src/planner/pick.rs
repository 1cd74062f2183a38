//! The pick along an approach: pre-pick, approach until contact, lift, pull out back
//! along the approach, post-pick, pre-place, rotate down, place, descend, release (the
//! pick counts from here), out-of-camera.

use super::motion::Guard;
use super::{MotionEnd, MotionError, Robot, TransitLog};
use crate::config::{PlannerConfig, PostPickPath};
use crate::kinematics::{IkError, JointVector, ToolOrientation};
use crate::physics::{Aabb, PhysicsScene};
use nalgebra::{Point3, Vector3};
use rapier3d::math::Pose;

/// A pick point is a rendered surface point: it lies within this of its parcel's box (m).
const ON_SURFACE: f32 = 0.01;

/// Why a pick failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PickFailure {
    /// A motion of the pick could not be carried out.
    #[error("{stage}: {error}")]
    Motion {
        /// Which waypoint.
        stage: &'static str,
        /// What went wrong.
        error: MotionError,
    },
    /// The approach went its whole length without the cup touching anything.
    #[error("the approach touched nothing")]
    NoContact,
    /// The tool touched a parcel, but no cup's lip lay on its face within the cups'
    /// tilt and stroke.
    #[error("the approach touched a parcel but no cup sealed on it")]
    NoSeal,
    /// The normal approach was asked where the observation gives no surface normal.
    #[error("no surface normal at the pixel to approach along")]
    NoNormal,
    /// The load pulled the parcel out of the cup (the suction force was exceeded).
    #[error("{stage}: the parcel was lost from the cup")]
    Dropped {
        /// The waypoint by which it was gone.
        stage: &'static str,
    },
}

impl PickFailure {
    /// The failure without its numbers (stage and kind), for counting failures by reason.
    pub fn kind(&self) -> String {
        match self {
            Self::Motion {
                stage,
                error: MotionError::Unreachable(_),
            } => format!("{stage}: unreachable"),
            Self::Motion {
                stage,
                error: MotionError::Timeout(_),
            } => format!("{stage}: timed out"),
            Self::NoContact => "approach: touched nothing".to_string(),
            Self::NoSeal => "approach: no cup sealed".to_string(),
            Self::NoNormal => "approach: no surface normal".to_string(),
            Self::Dropped { stage } => format!("{stage}: lost from the cup"),
        }
    }
}

/// How a pick comes in: the tool orientations to try, in order, and the direction the
/// tool moves in to the parcel (the parcel leaves along its opposite).
#[derive(Debug, Clone, PartialEq)]
pub struct PickAxis {
    /// Tried in order: the first for which the whole path plans is taken.
    pub orientations: Vec<ToolOrientation>,
    /// Unit direction of the approach, in the world.
    pub direction: Vector3<f64>,
}

impl PickAxis {
    /// The front approach: the tool along the wall's normal (+x), horizontal first, then
    /// pitched down by each of `planner.side_pitches` (low points); in and out along x.
    pub fn front(planner: &PlannerConfig) -> Self {
        Self {
            orientations: planner
                .side_pitches
                .iter()
                .map(|&pitch| ToolOrientation::Side { pitch })
                .collect(),
            direction: Vector3::x(),
        }
    }

    /// The top approach: the pad pointing down, in along -z and lifted straight up.
    pub fn top() -> Self {
        Self {
            orientations: vec![ToolOrientation::Down],
            direction: -Vector3::z(),
        }
    }

    /// An approach along `direction` (normalised), the tool axis along it.
    pub fn along(direction: Vector3<f64>) -> Self {
        let direction = direction.normalize();
        Self {
            orientations: vec![ToolOrientation::Along { axis: direction }],
            direction,
        }
    }
}

/// Where a pick's tool pressed on a parcel.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    /// The tool's pose (its x axis the cup axis) when the suction came on.
    pub tool: Pose,
    /// Centres of the cups that sealed, in the pad plane (tool y, tool z), m.
    pub sealed: Vec<[f32; 2]>,
}

/// A planned pick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PickPlan {
    /// Joint angles at the pre-pick waypoint.
    pub pre_pick: JointVector,
    /// The tool orientation of the pick, from the approach to post-pick.
    pub orientation: ToolOrientation,
}

/// What one pick did.
#[derive(Debug, Clone, PartialEq)]
pub struct PickOutcome {
    /// The parcel that was picked and placed (None: the pick failed).
    pub placed: Option<u32>,
    /// Why it failed, if it did.
    pub failure: Option<PickFailure>,
    /// The parcel under the pick point when the pick began (None: none within reach
    /// of the cup).
    pub under: Option<u32>,
    /// The parcel the cup took hold of (None: it touched none).
    pub grasped: Option<u32>,
    /// Where the tool pressed on the parcel it touched, and which cups sealed there
    /// (None: it touched none).
    pub contact: Option<Contact>,
    /// Whether the arm went back out of the camera's view along the line from the place
    /// (false: that move or the pick failed, and a joint move took it to its rest).
    pub returned: bool,
    /// What the arm's links did on the way.
    pub log: TransitLog,
}

impl PickOutcome {
    /// A pick that failed before the arm moved.
    pub fn not_tried(failure: PickFailure) -> Self {
        Self {
            placed: None,
            failure: Some(failure),
            under: None,
            grasped: None,
            contact: None,
            returned: true,
            log: TransitLog::default(),
        }
    }
}

impl Robot {
    /// Runs the pick at `p` along `axis` and returns the arm to the out-of-camera
    /// waypoint. A parcel still held when a motion fails is let go where it is.
    pub fn pick(
        &mut self,
        scene: &mut PhysicsScene,
        p: Point3<f64>,
        axis: &PickAxis,
    ) -> PickOutcome {
        scene.start_arm();
        self.log = TransitLog::default();
        self.grasped = None;
        self.contact = None;
        let under = scene.parcel_at(to_vector(p), ON_SURFACE).map(|(id, _)| id);
        let result = self.pick_and_place(scene, p, axis);
        // The pick is scored when the parcel is placed; the way back out of the camera's
        // view cannot undo it.
        if result.is_err() {
            scene.release();
        }
        let out = Point3::from(self.planner.out_of_camera) - self.tool_position();
        let speed = self.controller.tool_speed;
        let returned = result.is_ok()
            && self
                .line(scene, out, ToolOrientation::Down, speed, Guard::None, false)
                .is_ok();
        if !returned {
            let rest = self.rest;
            // The rest configuration is reachable from anywhere in joint space; a timeout
            // here only leaves the arm slightly off its rest pose.
            let _ = self.transit(scene, rest);
        }
        scene.stop_arm(&self.poses());
        let (placed, failure) = match result {
            Ok(id) => (Some(id), None),
            Err(failure) => (None, Some(failure)),
        };
        PickOutcome {
            placed,
            failure,
            under,
            grasped: self.grasped,
            contact: self.contact.take(),
            returned,
            log: std::mem::take(&mut self.log),
        }
    }

    /// The plan of a pick at `p` along `axis`: the first of its orientations for which an
    /// arm configuration reaches the whole pick path: pre-pick, contact, lift, pull-out and
    /// the line to post-pick (tried from the current state, then from each seed). `pull`
    /// is the planned pull-out distance.
    fn plan_pick(
        &mut self,
        p: Point3<f64>,
        axis: &PickAxis,
        pull: f64,
    ) -> Result<PickPlan, IkError> {
        let timer = std::time::Instant::now();
        let plan = &self.planner;
        let pre_pick = p - axis.direction * plan.pre_pick_distance;
        let legs = [Vector3::new(0.0, 0.0, plan.lift), -axis.direction * pull];
        let seeds: Vec<JointVector> = std::iter::once(self.state.q)
            .chain(self.ik.seeds())
            .collect();
        let mut last = None;
        let mut result = None;
        'orientations: for &orientation in &axis.orientations {
            for seed in &seeds {
                let attempt = self
                    .ik
                    .solve_from(&self.chain, &orientation.pose(p), seed)
                    .and_then(|q| {
                        let mut end = q;
                        for leg in legs {
                            end = self.line_end(&end, leg, orientation)?;
                        }
                        let here = Point3::from(self.chain.tool(&end).translation.vector);
                        self.line_end(&end, post_pick(plan, p, here) - here, orientation)?;
                        self.ik
                            .solve_from(&self.chain, &orientation.pose(pre_pick), &q)
                    });
                match attempt {
                    Ok(pre_pick) => {
                        result = Some(PickPlan {
                            pre_pick,
                            orientation,
                        });
                        break 'orientations;
                    }
                    Err(e) => last = Some(e),
                }
            }
        }
        self.ik_time += timer.elapsed();
        result.ok_or_else(|| last.expect("at least the current state was tried"))
    }

    /// Plans the pick at `p` along `axis` with no pull-out: the path that the arm's
    /// kinematics alone decide (see [`Self::plan_pick`]). Moves nothing.
    pub fn plan_path(&mut self, p: Point3<f64>, axis: &PickAxis) -> Result<PickPlan, IkError> {
        self.plan_pick(p, axis, 0.0)
    }

    /// Plans the pick at `p` along `axis` in the scene as it is: the pull-out distance
    /// from the parcel under `p` and its neighbours, then the whole path (see
    /// [`Self::plan_pick`]). Moves nothing.
    pub fn plan_pick_in(
        &mut self,
        scene: &PhysicsScene,
        p: Point3<f64>,
        axis: &PickAxis,
    ) -> Result<PickPlan, IkError> {
        let plan = &self.planner;
        let pull = match plan.post_pick_path {
            PostPickPath::Straight => {
                scene
                    .parcel_at(to_vector(p), ON_SURFACE)
                    .map_or(0.0, |(id, target)| {
                        let lifted = target.shifted(rapier3d::math::Vector::Z * plan.lift as f32);
                        pull_out_distance(
                            plan,
                            &lifted,
                            &scene.free_aabbs_except(Some(id)),
                            axis.direction,
                        )
                    })
            }
            PostPickPath::Direct => 0.0,
        };
        self.plan_pick(p, axis, pull)
    }

    /// The joint angles at the end of the line from `from` by `delta` in `orientation`.
    fn line_end(
        &self,
        from: &JointVector,
        delta: Vector3<f64>,
        orientation: ToolOrientation,
    ) -> Result<JointVector, IkError> {
        let (points, _) = self.solve_line(from, delta, orientation, false)?;
        Ok(*points.last().expect("a path starts with its first point"))
    }

    fn pick_and_place(
        &mut self,
        scene: &mut PhysicsScene,
        p: Point3<f64>,
        axis: &PickAxis,
    ) -> Result<u32, PickFailure> {
        let plan = self.planner.clone();
        let speeds = self.controller.clone();
        let stage =
            |stage: &'static str| move |error: MotionError| PickFailure::Motion { stage, error };
        use ToolOrientation::Down;

        let PickPlan {
            pre_pick,
            orientation,
        } = self
            .plan_pick_in(scene, p, axis)
            .map_err(|e| PickFailure::Motion {
                stage: "pre-pick",
                error: e.into(),
            })?;
        self.transit(scene, pre_pick).map_err(stage("pre-pick"))?;

        // Approach: planned to just past where the sensor would touch a parcel.
        let tool = self.poses().tool;
        let sensor = self.geometry.sensor_pose(&tool);
        let limit = plan.approach_limit;
        let free = scene
            .sensor_clearance(
                &sensor,
                &self.geometry.sensor,
                to_vector(Point3::from(axis.direction)),
                limit as f32,
            )
            .map_or(limit, |d| {
                (f64::from(d) + plan.approach_overshoot).min(limit)
            });
        let end = self
            .line(
                scene,
                axis.direction * free,
                orientation,
                speeds.approach_speed,
                Guard::Sensor,
                true,
            )
            .map_err(stage("approach"))?;
        let MotionEnd::Contact(id) = end else {
            return Err(PickFailure::NoContact);
        };
        let tool = self.poses().tool;
        let hold = scene.attach(id, &self.poses());
        self.contact = Some(Contact {
            tool,
            sealed: hold.cups.clone(),
        });
        if hold.is_empty() {
            return Err(PickFailure::NoSeal);
        }
        self.grasped = Some(id);

        let lift = Vector3::new(0.0, 0.0, plan.lift);
        self.line(
            scene,
            lift,
            orientation,
            speeds.pull_speed,
            Guard::None,
            false,
        )
        .map_err(stage("lift"))?;
        if plan.post_pick_path == PostPickPath::Straight {
            let out = scene.held_aabb(&self.poses().tool).map_or(0.0, |held| {
                pull_out_distance(&plan, &held, &scene.free_aabbs(), axis.direction)
            });
            self.line(
                scene,
                -axis.direction * out,
                orientation,
                speeds.pull_speed,
                Guard::None,
                false,
            )
            .map_err(stage("pull out"))?;
        }
        let here = self.tool_position();
        let post_pick = post_pick(&plan, p, here);
        self.line(
            scene,
            post_pick - here,
            orientation,
            speeds.pull_speed,
            Guard::None,
            false,
        )
        .map_err(stage("post-pick"))?;
        let held = |scene: &PhysicsScene, stage| {
            (scene.held() == Some(id))
                .then_some(())
                .ok_or(PickFailure::Dropped { stage })
        };
        held(scene, "post-pick")?;

        let pre_place = Point3::new(post_pick.x, post_pick.y, plan.pre_place_height);
        // A front pick carries the parcel level to pre-place, then turns it down; the
        // other approaches turn on the way.
        if let ToolOrientation::Side { .. } = orientation {
            self.transit_to(scene, pre_place, ToolOrientation::SIDE)
                .map_err(stage("pre-place"))?;
        }
        self.transit_to(scene, pre_place, Down)
            .map_err(stage("rotate down"))?;
        let place = self.place;
        self.transit(scene, place).map_err(stage("place"))?;
        let descent = Vector3::new(0.0, 0.0, plan.release_height - plan.place[2]);
        self.line(scene, descent, Down, speeds.tool_speed, Guard::Held, false)
            .map_err(stage("descend"))?;
        held(scene, "place")?;
        // Release onto the conveyor: it takes the parcel away.
        scene.remove(id);
        Ok(id)
    }
}

/// The post-pick waypoint of a pick at `p` with the tool now `here`: `post_pick_offset`
/// from `p`, and no lower than `here` (a parcel lifted off a heap is not lowered into
/// its neighbours on the way).
fn post_pick(plan: &PlannerConfig, p: Point3<f64>, here: Point3<f64>) -> Point3<f64> {
    let mut post = p + Vector3::from(plan.post_pick_offset);
    post.z = post.z.max(here.z);
    post
}

/// How far a held parcel with box `held` must go back against the approach `direction`
/// for it to lie `pull_clearance` clear of the `others` within `pull_clearance` of it,
/// measured along the direction (a front pick: its back face in front of their front
/// faces; a top pick: its bottom above their tops).
fn pull_out_distance(
    plan: &PlannerConfig,
    held: &Aabb,
    others: &[Aabb],
    direction: Vector3<f64>,
) -> f64 {
    let clearance = plan.pull_clearance as f32;
    let d = direction.map(|c| c as f32);
    // The extent of a box along d: the largest and smallest of d . corner.
    let reach = |b: &Aabb, far: bool| -> f32 {
        (0..3)
            .map(|i| {
                let (lo, hi) = (b.min[i] * d[i], b.max[i] * d[i]);
                if far { lo.max(hi) } else { lo.min(hi) }
            })
            .sum()
    };
    let distance = others
        .iter()
        .filter(|b| b.gap(held) <= clearance)
        .map(|b| reach(held, true) - reach(b, false) + clearance)
        .fold(0.0f32, f32::max);
    distance.into()
}

fn to_vector(p: Point3<f64>) -> rapier3d::math::Vector {
    rapier3d::math::Vector::new(p.x as f32, p.y as f32, p.z as f32)
}
