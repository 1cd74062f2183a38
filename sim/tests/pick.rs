//! The physical pick: a bottom pull takes its own column only, the arm does not push the
//! parcel it holds, an overloaded grip fails the pick, a
//! parcel pinned by the ones above is lost from the cup, the way out of the camera's
//! view cannot undo a placed pick.

mod common;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unload_sim::config::PostPickPath;
use unload_sim::physics::SceneLayout;
use unload_sim::{EnvConfig, StepInfo, UnloadEnv};

/// Pulls the bottom parcel of the middle column j = 2 on seed 3 with `path`; returns the
/// step's info and, per other column, the largest distance one of its parcels moved.
fn bottom_pull(path: PostPickPath) -> (StepInfo, Vec<(usize, f32)>) {
    let mut config = EnvConfig::default();
    config.robot.planner.post_pick_path = path;
    let layout = SceneLayout::generate(&config.scene, &mut ChaCha8Rng::seed_from_u64(3));
    let mut env = UnloadEnv::new(config).unwrap();
    let observation = env.reset(3);
    let scene = env.scene().unwrap();
    let id = 2;
    let c = scene.center(id).unwrap();
    let action = common::pixel_of(&env, [c.x - 0.125, c.y, c.z + 0.06]).unwrap();
    assert_eq!(observation.segmentation[action.index()], id as i32);
    let before: Vec<_> = layout
        .parcels
        .iter()
        .map(|p| (p.id as usize % 6, p.id, scene.center(p.id).unwrap()))
        .collect();
    let info = env.step(action).unwrap().info;
    let scene = env.scene().unwrap();
    let moved = (0..6)
        .filter(|&j| j != 2)
        .map(|j| {
            let worst = before
                .iter()
                .filter(|(column, _, _)| *column == j)
                .map(|(_, id, c)| scene.center(*id).map_or(f32::INFINITY, |n| n.distance(*c)))
                .fold(0.0f32, f32::max);
            (j, worst)
        })
        .collect();
    (info, moved)
}

#[test]
fn a_straight_bottom_pull_leaves_the_neighbouring_columns_in_place() {
    let (info, moved) = bottom_pull(PostPickPath::Straight);
    assert!(info.success, "{info:?}");
    for (column, distance) in moved {
        assert!(
            distance < 0.02,
            "column {column} moved {distance:.3} m ({info:?})"
        );
    }
}

#[test]
fn the_direct_path_drags_the_neighbouring_columns_along() {
    let (info, moved) = bottom_pull(PostPickPath::Direct);
    let dragged = moved.iter().filter(|(_, d)| *d >= 0.02).count();
    assert!(dragged >= 2, "{moved:?} ({info:?})");
    // The straight pull disturbs the column above the pick; the direct one parcels of
    // other columns too.
    let (straight, _) = bottom_pull(PostPickPath::Straight);
    assert!(
        info.disturbed > straight.disturbed,
        "direct {info:?}, straight {straight:?}"
    );
}

fn default_suction() -> f32 {
    EnvConfig::default().robot.tool.cup.cup_force()
}

#[test]
fn a_grip_weaker_than_the_parcels_weight_drops_it_and_fails_the_pick() {
    // 0.5 kg weighs 4.9 N; 5 N of suction with friction 0.5 holds 2.5 N along the face.
    for (suction, holds) in [(5.0, false), (default_suction(), true)] {
        let mut config = EnvConfig::default();
        let cup = &mut config.robot.tool.cup;
        cup.rated_force *= suction / cup.cup_force();
        let mut env = UnloadEnv::new(config).unwrap();
        env.reset(3);
        let scene = env.scene().unwrap();
        let c = scene.center(41).unwrap();
        let action = common::pixel_of(&env, [c.x - 0.125, c.y, c.z]).unwrap();
        let info = env.step(action).unwrap().info;
        assert_eq!(info.success, holds, "{suction} N: {info:?}");
        if !holds {
            let failure = info.failure.unwrap_or_default();
            assert!(failure.contains("lost from the cup"), "{failure}");
        }
    }
}

#[test]
fn a_parcel_the_grip_carries_alone_is_lost_when_others_press_on_it_from_above() {
    // 2 kg cubes: one alone loads the cup with 19.6 N along its face (75 N held).
    // Pulled from under the five above it in its column, it
    // drags 98 N of load on its top (friction 1.0) and is tipped by it as it comes out:
    // more than the cup holds (with the grip's limits lifted the same pull succeeds).
    let pull = |mass: f32, id: u32| {
        let mut config = EnvConfig::default();
        config.scene.parcel.mass = mass;
        let mut env = UnloadEnv::new(config).unwrap();
        let observation = env.reset(3);
        let c = env.scene().unwrap().center(id).unwrap();
        let action = common::pixel_of(&env, [c.x - 0.125, c.y, c.z + 0.06]).unwrap();
        assert_eq!(observation.segmentation[action.index()], id as i32);
        env.step(action).unwrap().info
    };
    // The middle column j = 2: bottom parcel 2, top parcel 6 * 6 + 2.
    let (bottom, top) = (2, 38);
    let alone = pull(2.0, top);
    assert!(alone.success, "the top 2 kg parcel: {alone:?}");
    let pinned = pull(2.0, bottom);
    assert!(!pinned.success, "the pinned 2 kg parcel: {pinned:?}");
    let failure = pinned.failure.unwrap_or_default();
    assert!(failure.contains("lost from the cup"), "{failure}");
    // The same pull under 0.5 kg parcels (25 N on its top) holds.
    let light = pull(0.5, bottom);
    assert!(light.success, "the pinned 0.5 kg parcel: {light:?}");
}

#[test]
fn a_failed_move_out_of_the_cameras_view_keeps_the_placed_pick_scored() {
    let mut config = EnvConfig::default();
    // Out of view behind the base on its far side: the IK reaches it from the rest seed,
    // but the straight line to it from the place passes over the base, where no posture
    // holds the cup down.
    config.robot.planner.out_of_camera = [-0.35, 1.0, 0.5];
    let (mut robot, mut scene, _) = common::robot_and_scene(&config, 3);
    scene.settle();
    let top = 41;
    let c = scene.center(top).unwrap();
    let p = nalgebra::Point3::new(c.x - 0.125, c.y, c.z).cast::<f64>();
    let front = unload_sim::planner::PickAxis::front(&config.robot.planner);
    let outcome = robot.pick(&mut scene, p, &front);
    assert!(!outcome.returned, "the way back should fail: {outcome:?}");
    assert_eq!((outcome.placed, &outcome.failure), (Some(top), &None));

    let mut env = UnloadEnv::new(config).unwrap();
    env.reset(3);
    let action = common::pixel_of(&env, [c.x - 0.125, c.y, c.z]).unwrap();
    let info = env.step(action).unwrap().info;
    assert!(info.success, "{info:?}");
    assert_eq!((info.removed, info.remaining), (1, 41), "{info:?}");
}

#[test]
fn the_arm_does_not_push_the_parcel_it_holds() {
    let config = EnvConfig::default();
    let (robot, mut scene, _) = common::robot_and_scene(&config, 3);
    scene.settle();
    // The parcel centred on the cup's tip: the wrist link's capsule (A5) reaches into it
    // (the cup's own contact is off through the grip joint), so any contact between the
    // arm and the parcel would push it out of the grip.
    let poses = robot.poses();
    let top = 41;
    assert!(scene.place(top, poses.tool.translation));
    scene.attach(top, &poses);
    scene.start_arm();
    let start = scene.center(top).unwrap();
    for _ in 0..60 {
        scene.step_with_arm(&poses, &poses);
    }
    assert_eq!(scene.held(), Some(top), "the grip let go");
    let moved = scene.center(top).unwrap().distance(start);
    assert!(moved < 0.005, "the held parcel moved {moved:.3} m");
}
