//! Inverse kinematics reproduces wall poses within 2 mm (with the floor rule, the cup tilted
//! where the planner would tilt it) and reports unreachable ones; the PD controller tracks
//! a trajectory.

use nalgebra::Point3;
use unload_sim::config::{RobotConfig, SceneConfig};
use unload_sim::control::{JointState, JointTrajectory, PdController};
use unload_sim::kinematics::{Chain, IkError, JointVector, ToolOrientation};

#[test]
fn ik_solutions_reach_wall_poses_within_2_mm_and_respect_limits() {
    let robot = RobotConfig::default();
    let chain = Chain::new(&robot);
    let ik = unload_sim::kinematics::IkSolver::new(robot.ik.clone());
    let scene = SceneConfig::default();
    let w = &scene.wall;
    let mut q = chain.home();
    for k in 0..w.rows {
        for j in 0..w.columns {
            let [x, y, z] = w.first_center;
            let face = Point3::new(
                f64::from(x - scene.parcel.edge / 2.0),
                f64::from(y - w.column_pitch * j as f32),
                f64::from(z + w.row_pitch * k as f32) + 0.06,
            );
            for p in [face, face - nalgebra::Vector3::new(0.5, 0.0, 0.0)] {
                // The cup as tilted as the planner would take it: the first pitch that works.
                let (target, solved) = robot
                    .planner
                    .side_pitches
                    .iter()
                    .map(|&pitch| {
                        let target = ToolOrientation::Side { pitch }.pose(p);
                        (target, ik.solve(&chain, &target, &q))
                    })
                    .find(|(_, solved)| solved.is_ok())
                    .unwrap_or_else(|| panic!("{p}: unreachable at every configured pitch"));
                q = solved.unwrap();
                let reached = chain.tool(&q);
                let error = (reached.translation.vector - target.translation.vector).norm();
                assert!(error < 0.002, "{p}: missed by {error} m");
                assert_eq!(chain.clamp(&q), q, "{p}: solution outside the joint limits");
                let (link, z) = chain.lowest_link(&q);
                assert!(z >= 0.0, "{p}: link {link} {z:.3} m, below the floor");
                let angle = reached.rotation.angle_to(&target.rotation);
                assert!(angle < 0.01, "{p}: orientation off by {angle} rad");
            }
        }
    }
}

#[test]
fn unreachable_poses_are_errors() {
    let robot = RobotConfig::default();
    let chain = Chain::new(&robot);
    let ik = unload_sim::kinematics::IkSolver::new(robot.ik.clone());
    let far = ToolOrientation::SIDE.pose(Point3::new(3.5, 0.0, 1.0));
    match ik.solve(&chain, &far, &chain.home()) {
        Err(IkError::Unreachable { position_error, .. }) => assert!(position_error > 0.5),
        other => panic!("3.5 m away is beyond the 2.1 m reach, got {other:?}"),
    }
}

#[test]
fn the_floor_rule_rejects_postures_with_a_link_below_the_floor() {
    let mut robot = RobotConfig::default();
    robot.ik.reject_below_floor = false;
    let chain = Chain::new(&robot);
    // The bottom-right parcel's face, low: only the "over" postures reach it.
    let low_corner = ToolOrientation::SIDE.pose(Point3::new(1.77, -0.675, 0.19));
    let q = unload_sim::kinematics::IkSolver::new(robot.ik.clone())
        .solve(&chain, &low_corner, &chain.home())
        .expect("reachable when the floor is ignored");
    assert!(chain.lowest_link(&q).1 < 0.0, "{:?}", chain.lowest_link(&q));
    robot.ik.reject_below_floor = true;
    let ik = unload_sim::kinematics::IkSolver::new(robot.ik.clone());
    match ik.solve(&chain, &low_corner, &chain.home()) {
        Err(IkError::BelowFloor { link, depth }) => assert!(depth > 0.0, "{link} {depth}"),
        other => panic!("expected a posture below the floor, got {other:?}"),
    }
}

#[test]
fn the_tool_axis_is_flange_x_and_the_tip_lies_beyond_the_flange() {
    let robot = RobotConfig::default();
    let chain = Chain::new(&robot);
    let q = JointVector::from(robot.ik.seeds[1]);
    let flange = chain.link_frames(&q)[5];
    let tool = chain.tool(&q);
    let axis = flange.rotation * nalgebra::Vector3::x();
    let offset = tool.translation.vector - flange.translation.vector;
    assert!((offset - axis * robot.tool.offset).norm() < 1e-12);
    // This seed is a side pose: the tool axis points along world +x.
    assert!(
        (axis - ToolOrientation::SIDE.axis()).norm() < 0.01,
        "{axis}"
    );
    assert!((ToolOrientation::Down.axis() - nalgebra::Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
}

#[test]
fn pd_controller_tracks_a_trajectory_to_its_goal() {
    let robot = RobotConfig::default();
    let chain = Chain::new(&robot);
    let pd = PdController::new(&robot.controller);
    let start = JointVector::from(robot.ik.seeds[1]);
    let goal = start + JointVector::new(0.5, -0.3, 0.2, 0.4, -0.2, 1.0);
    let trajectory = JointTrajectory::new(vec![start, goal], 2.0, 40.0, 0.0, 1.0);
    let mut state = JointState::at_rest(start);
    let dt = 1.0 / 240.0;
    let mut t = 0.0;
    let mut worst: f64 = 0.0;
    while t < trajectory.duration() + 0.5 {
        pd.step(&chain, &mut state, &trajectory.sample(t), dt);
        t += dt;
        worst = worst.max((trajectory.sample(t).q - state.q).amax());
    }
    assert!(worst < 0.02, "tracking error reached {worst} rad");
    assert!(
        (goal - state.q).amax() < 1e-3,
        "ended {} rad off",
        (goal - state.q).amax()
    );
}
