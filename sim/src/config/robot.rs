//! Robot config: the KR70 chain, limits, tool, controller, IK and planner (`assets/robot.toml`).

use super::ToolConfig;
use super::toml_file::toml_config;
use super::{finite, non_negative, positive};
use anyhow::{Result, bail, ensure};
use serde::Deserialize;

/// Number of joints of the arm.
pub const JOINTS: usize = 6;

/// A joint's rotation axis in its child frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// The frame's x axis.
    X,
    /// The frame's y axis.
    Y,
    /// The frame's z axis.
    Z,
}

/// One revolute joint and the link it moves.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    /// Name (A1..A6).
    pub name: String,
    /// Joint origin in the parent frame (m).
    pub origin_xyz: [f64; 3],
    /// Joint frame orientation in the parent frame, URDF roll-pitch-yaw (rad).
    pub origin_rpy: [f64; 3],
    /// Rotation axis in the joint frame.
    pub axis: Axis,
    /// Lower joint limit (rad).
    pub lower: f64,
    /// Upper joint limit (rad).
    pub upper: f64,
    /// Mass of the child link (kg); informational, the links are driven kinematically.
    pub link_mass: f64,
    /// Radius of the child link's collision capsule (m).
    pub radius: f32,
}

/// The fixed robot base.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaseConfig {
    /// Radius of the base cylinder (m).
    pub radius: f32,
    /// Height of the base cylinder (m).
    pub height: f32,
}

/// PD joint controller and trajectory timing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Proportional gain (1/s^2).
    pub kp: f64,
    /// Derivative gain (1/s).
    pub kd: f64,
    /// Largest joint acceleration the actuators give (rad/s^2).
    pub max_acceleration: f64,
    /// Controller integration steps per physics step.
    pub substeps: usize,
    /// Joint speed limit used to time trajectories (rad/s).
    pub max_joint_speed: f64,
    /// Tool speed limit of free motions (m/s).
    pub tool_speed: f64,
    /// Tool speed limit of the approach to the parcel (m/s).
    pub approach_speed: f64,
    /// Tool speed limit while lifting and pulling the parcel out (m/s).
    pub pull_speed: f64,
    /// A motion is done once every joint is this close to its goal (rad)...
    pub settle_tolerance: f64,
    /// ...and this slow (rad/s).
    pub settle_speed: f64,
    /// Timeout = timeout_factor * planned duration + timeout_slack.
    pub timeout_factor: f64,
    /// See `timeout_factor` (s).
    pub timeout_slack: f64,
}

/// Damped-least-squares inverse kinematics.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkConfig {
    /// Damping lambda of the least-squares step.
    pub damping: f64,
    /// Iterations per seed before giving up.
    pub max_iterations: usize,
    /// Largest joint change per iteration (rad).
    pub max_step: f64,
    /// Accepted tool position error (m).
    pub position_tolerance: f64,
    /// Accepted tool orientation error (rad).
    pub orientation_tolerance: f64,
    /// Spacing of the IK points along straight tool paths (m).
    pub path_step: f64,
    /// Whether a posture with a link capsule (A2..A6, the cup included) below the floor
    /// z = 0 is rejected: true, the arm respects the floor and the lower bottom-row
    /// corners are out of reach; false, the "over" postures reach them with the elbow
    /// under the floor.
    pub reject_below_floor: bool,
    /// Extra start configurations, tried after the current state and before home.
    pub seeds: Vec<[f64; JOINTS]>,
}

/// How the grasped parcel leaves the wall after the lift.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PostPickPath {
    /// Back along the approach axis until the parcel clears its neighbours, then to the
    /// post-pick waypoint: the neighbours are not dragged along.
    Straight,
    /// One straight line from the contact point to the post-pick waypoint: the parcel
    /// moves sideways while still between its neighbours and shoves them.
    Direct,
}

/// Waypoints of the side pick.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Pre-pick stands this far in front of the pick point (along -x).
    pub pre_pick_distance: f64,
    /// Downward tilts of the cup (rad, the tool axis pitched from the horizontal) tried in
    /// order for each pick; the first for which the whole pick path plans is used. The
    /// approach and the pull-out still run along the wall's normal (x).
    pub side_pitches: Vec<f64>,
    /// The approach gives up after this distance without contact.
    pub approach_limit: f64,
    /// Lift of the grasped parcel before it is pulled (m).
    pub lift: f64,
    /// Post-pick = pick point + this offset.
    pub post_pick_offset: [f64; 3],
    /// The path from the lifted grasp to the post-pick waypoint.
    pub post_pick_path: PostPickPath,
    /// With the straight path, the held parcel's back face is pulled this far in front
    /// of the front faces of the parcels next to it before it moves sideways (m).
    pub pull_clearance: f64,
    /// Height of the pre-place waypoint (m).
    pub pre_place_height: f64,
    /// Place waypoint (tool down).
    pub place: [f64; 3],
    /// The descent at the place ends at this tool height unless the parcel touches first.
    pub release_height: f64,
    /// Where the arm waits while the picture is taken (tool down).
    pub out_of_camera: [f64; 3],
    /// Physics runs while any arm part is closer than this to a parcel (m).
    pub clearance: f64,
    /// The approach is planned this far past where the sensor would first touch (m).
    pub approach_overshoot: f64,
}

/// The whole robot config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotConfig {
    /// The chain, base to flange.
    pub joints: Vec<JointConfig>,
    /// Home configuration: the IK rest pose.
    pub home: [f64; JOINTS],
    /// The fixed base.
    pub base: BaseConfig,
    /// The suction tool.
    pub tool: ToolConfig,
    /// Joint controller.
    pub controller: ControllerConfig,
    /// Inverse kinematics.
    pub ik: IkConfig,
    /// Pick waypoints.
    pub planner: PlannerConfig,
}

toml_config!(RobotConfig, "robot config", "assets/robot.toml");

impl RobotConfig {
    /// Checks the values are meaningful.
    pub fn validate(&self) -> Result<()> {
        if self.joints.len() != JOINTS {
            bail!(
                "the robot must have exactly {JOINTS} [[joints]], found {}",
                self.joints.len()
            );
        }
        for j in &self.joints {
            finite(&format!("joint {} origin_xyz", j.name), &j.origin_xyz)?;
            finite(&format!("joint {} origin_rpy", j.name), &j.origin_rpy)?;
            ensure!(
                j.lower.is_finite() && j.upper.is_finite() && j.lower < j.upper,
                "joint {}: lower limit {} must be below upper limit {}",
                j.name,
                j.lower,
                j.upper
            );
            positive(&format!("joint {} radius", j.name), j.radius.into())?;
            non_negative(&format!("joint {} link_mass", j.name), j.link_mass)?;
        }
        finite("home", &self.home)?;
        positive("base.radius", self.base.radius.into())?;
        positive("base.height", self.base.height.into())?;
        self.tool.validate()?;
        let c = &self.controller;
        positive("controller.kp", c.kp)?;
        positive("controller.kd", c.kd)?;
        positive("controller.max_acceleration", c.max_acceleration)?;
        ensure!(c.substeps >= 1, "controller.substeps must be at least 1");
        positive("controller.max_joint_speed", c.max_joint_speed)?;
        positive("controller.tool_speed", c.tool_speed)?;
        positive("controller.approach_speed", c.approach_speed)?;
        positive("controller.pull_speed", c.pull_speed)?;
        positive("controller.settle_tolerance", c.settle_tolerance)?;
        positive("controller.settle_speed", c.settle_speed)?;
        ensure!(
            c.timeout_factor >= 1.0,
            "controller.timeout_factor must be at least 1, got {}",
            c.timeout_factor
        );
        non_negative("controller.timeout_slack", c.timeout_slack)?;
        let ik = &self.ik;
        positive("ik.damping", ik.damping)?;
        ensure!(
            ik.max_iterations >= 1,
            "ik.max_iterations must be at least 1"
        );
        positive("ik.max_step", ik.max_step)?;
        positive("ik.position_tolerance", ik.position_tolerance)?;
        positive("ik.orientation_tolerance", ik.orientation_tolerance)?;
        positive("ik.path_step", ik.path_step)?;
        for seed in &ik.seeds {
            finite("ik.seeds", seed)?;
        }
        let p = &self.planner;
        positive("planner.pre_pick_distance", p.pre_pick_distance)?;
        positive("planner.approach_limit", p.approach_limit)?;
        ensure!(
            !p.side_pitches.is_empty()
                && p.side_pitches
                    .iter()
                    .all(|a| a.is_finite() && a.abs() < std::f64::consts::FRAC_PI_2),
            "planner.side_pitches must list at least one tilt, each within (-pi/2, pi/2), got {:?}",
            p.side_pitches
        );
        non_negative("planner.lift", p.lift)?;
        finite("planner.post_pick_offset", &p.post_pick_offset)?;
        non_negative("planner.pull_clearance", p.pull_clearance)?;
        finite("planner.pre_place_height", &[p.pre_place_height])?;
        finite("planner.place", &p.place)?;
        finite("planner.release_height", &[p.release_height])?;
        finite("planner.out_of_camera", &p.out_of_camera)?;
        ensure!(
            p.clearance > f64::from(self.tool.sensor_depth),
            "planner.clearance ({}) must exceed tool.sensor_depth ({}): the sensor is checked \
             only within the clearance",
            p.clearance,
            self.tool.sensor_depth
        );
        non_negative("planner.approach_overshoot", p.approach_overshoot)?;
        Ok(())
    }
}
