//! The low-level module: the arm (chain, IK, PD controller, collision geometry) and the
//! pick's waypoint sequence along an approach, executed in the physics scene.

mod motion;
mod pick;
mod transit_log;

pub use motion::{MotionEnd, MotionError};
pub use pick::{Contact, PickAxis, PickFailure, PickOutcome, PickPlan};
pub use transit_log::TransitLog;

use crate::config::{ControllerConfig, IkConfig, JOINTS, PlannerConfig, RobotConfig, SceneConfig};
use crate::control::{JointState, PdController};
use crate::kinematics::{Chain, IkError, IkSolver, JointVector, ToolOrientation};
use crate::physics::{ArmGeometry, ArmPoses};
use nalgebra::{Point3, Vector3};
use std::time::Duration;

/// The arm and its planner; owns the arm's joint state across decisions.
#[derive(Debug, Clone)]
pub struct Robot {
    chain: Chain,
    ik: IkSolver,
    pd: PdController,
    geometry: ArmGeometry,
    controller: ControllerConfig,
    ik_config: IkConfig,
    planner: PlannerConfig,
    /// Per link, an upper bound on the distance from its frame's origin to any point of
    /// it (the flange link: the cup and a held parcel) (m).
    extent: [f64; JOINTS],
    /// Joint configuration at the out-of-camera waypoint.
    rest: JointVector,
    /// Joint configuration at the place waypoint, from which the descent is reachable
    /// (solved once: the place is the same for every pick, whatever posture picked).
    place: JointVector,
    state: JointState,
    ik_time: Duration,
    /// Simulated seconds of arm motion since the last [`Self::take_clock`].
    clock: f64,
    /// What the arm did during the running pick.
    log: TransitLog,
    /// The parcel the running pick's cup took hold of.
    grasped: Option<u32>,
    /// Where the running pick's tool pressed on a parcel, and the cups that sealed.
    contact: Option<Contact>,
}

impl Robot {
    /// Builds the arm; fails if the out-of-camera or the place waypoint (with the descent)
    /// cannot be reached.
    pub fn new(config: &RobotConfig, scene: &SceneConfig) -> anyhow::Result<Self> {
        let chain = Chain::new(config);
        let ik = IkSolver::new(config.ik.clone());
        let geometry = ArmGeometry::new(&chain, config);
        let extent = std::array::from_fn(|i| {
            if i == JOINTS - 1 {
                // The cup and a held parcel, whose farthest corner lies within its diagonal
                // of the cup tip.
                config.tool.offset + scene.largest_diagonal() + f64::from(config.tool.body_radius)
            } else {
                chain.child_offset(i).norm() + f64::from(config.joints[i].radius)
            }
        });
        let seed = config
            .ik
            .seeds
            .first()
            .map_or(chain.home(), |s| JointVector::from(*s));
        let mut robot = Self {
            chain,
            ik,
            pd: PdController::new(&config.controller),
            geometry,
            controller: config.controller.clone(),
            ik_config: config.ik.clone(),
            planner: config.planner.clone(),
            extent,
            rest: seed,
            place: seed,
            state: JointState::at_rest(seed),
            ik_time: Duration::ZERO,
            clock: 0.0,
            log: TransitLog::default(),
            grasped: None,
            contact: None,
        };
        let plan = &config.planner;
        let down = |p: [f64; 3]| ToolOrientation::Down.pose(Point3::from(p));
        robot.rest = robot
            .ik
            .solve(&robot.chain, &down(plan.out_of_camera), &seed)
            .map_err(|e| {
                anyhow::anyhow!("the out-of-camera waypoint {:?}: {e}", plan.out_of_camera)
            })?;
        robot.place = robot
            .ik
            .solve(&robot.chain, &down(plan.place), &seed)
            .and_then(|q| {
                let descent = Vector3::new(0.0, 0.0, plan.release_height - plan.place[2]);
                robot.solve_line(&q, descent, ToolOrientation::Down, false)?;
                Ok(q)
            })
            .map_err(|e| {
                anyhow::anyhow!("the place waypoint {:?} and the descent: {e}", plan.place)
            })?;
        robot.reset();
        Ok(robot)
    }

    /// The kinematic chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The IK solver.
    pub fn ik(&self) -> &IkSolver {
        &self.ik
    }

    /// The arm's collision geometry.
    pub fn geometry(&self) -> &ArmGeometry {
        &self.geometry
    }

    /// Current joint state.
    pub fn state(&self) -> &JointState {
        &self.state
    }

    /// Puts the arm at rest at the out-of-camera waypoint (episode start).
    pub fn reset(&mut self) {
        self.state = JointState::at_rest(self.rest);
    }

    /// Link and tool poses at the current joint state.
    pub fn poses(&self) -> ArmPoses {
        ArmGeometry::poses(&self.chain, &self.state.q)
    }

    /// The cup tip position at the current joint state.
    pub fn tool_position(&self) -> Point3<f64> {
        Point3::from(self.chain.tool(&self.state.q).translation.vector)
    }

    /// Wall-clock time spent in inverse kinematics since the last call (profiling only).
    pub fn take_ik_time(&mut self) -> Duration {
        std::mem::take(&mut self.ik_time)
    }

    /// Simulated seconds the arm moved since the last call.
    pub fn take_clock(&mut self) -> f64 {
        std::mem::take(&mut self.clock)
    }

    /// Joint angles for the tool at `position` with `orientation`, from the current state.
    fn solve(
        &mut self,
        position: Point3<f64>,
        orientation: ToolOrientation,
        seed: &JointVector,
    ) -> Result<JointVector, IkError> {
        let start = std::time::Instant::now();
        let result = self
            .ik
            .solve(&self.chain, &orientation.pose(position), seed);
        self.ik_time += start.elapsed();
        result
    }
}
