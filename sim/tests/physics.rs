//! The wall's physics: it stands at rest, pulled supports make parcels fall, and parcels
//! that left the workspace are removed with a time penalty.

mod common;

use unload_sim::EnvConfig;

#[test]
fn wall_left_alone_for_ten_seconds_stays_put() {
    let config = EnvConfig::default();
    for seed in [0, 7] {
        let (_, mut scene, layout) = common::robot_and_scene(&config, seed);
        let steps = (10.0 / scene.dt()).ceil() as usize;
        for _ in 0..steps {
            scene.step();
        }
        assert_eq!(scene.parcels().len(), 42);
        for spawn in &layout.parcels {
            let now = scene.center(spawn.id).unwrap();
            let start = rapier3d::math::Vector::from(spawn.center);
            let moved = now.distance(start);
            assert!(
                moved < 0.01,
                "seed {seed}: parcel {} moved {moved:.4} m",
                spawn.id
            );
        }
    }
}

#[test]
fn pulling_a_bottom_parcel_drops_the_parcels_above() {
    let mut env = common::env();
    let observation = env.reset(3);
    let scene = env.scene().unwrap();
    // Bottom row, middle column: aim a little above the centre of its front face.
    let id = 2;
    let c = scene.center(id).unwrap();
    let face = [c.x - 0.125, c.y, c.z + 0.07];
    let action = common::pixel_of(&env, face).unwrap();
    assert_eq!(observation.segmentation[action.index()], id as i32);
    let before: Vec<(u32, f32)> = scene
        .parcels()
        .iter()
        .map(|p| (p.id, scene.pose(p).translation.z))
        .collect();
    let result = env.step(action).unwrap();
    assert!(result.info.in_workspace);
    let scene = env.scene().unwrap();
    let dropped = before
        .iter()
        .filter(|(other, _)| *other != id)
        .filter_map(|(other, z)| scene.center(*other).map(|c| z - c.z))
        .fold(0.0f32, f32::max);
    assert!(
        dropped >= 0.2,
        "no parcel above the pulled one fell: largest drop {dropped:.3} m ({:?})",
        result.info
    );
    assert!(result.info.disturbed >= 1, "{:?}", result.info);
}

#[test]
fn a_parcel_behind_the_wall_is_removed_with_a_time_penalty() {
    let mut env = common::env();
    env.reset(5);
    // The top-right parcel, put on the floor behind the wall (x = 2.7 > W_I's 2.5).
    let observation = env.place_parcel(41, [2.7, -0.67, 0.125]).unwrap();
    assert!(env.scene().unwrap().center(41).is_some());
    let action = common::floor_pixel(&observation);
    let result = env.step(action).unwrap();
    assert!(!result.info.in_workspace);
    assert_eq!(result.info.fallen_out, 1, "{:?}", result.info);
    assert_eq!(result.info.removed, 2, "{:?}", result.info);
    assert_eq!(result.info.remaining, 40);
    assert_eq!(env.t(), 2, "t advances by the parcels removed");
    assert!(env.scene().unwrap().center(41).is_none());
    assert_eq!(env.summary().fallen, 1);
}

/// Deepest penetration into the floor of the top-right parcel dropped from 1.4 m in
/// front of the wall, with the given soft-CCD distance.
fn floor_penetration_of_a_drop(soft_ccd_prediction: f32) -> f32 {
    let mut config = EnvConfig::default();
    config.scene.physics.soft_ccd_prediction = soft_ccd_prediction;
    let (_, mut scene, _) = common::robot_and_scene(&config, 0);
    let id = 41;
    assert!(scene.place(id, rapier3d::math::Vector::new(1.2, 0.0, 1.5)));
    let mut deepest = 0.0f32;
    for _ in 0..120 {
        scene.step();
        let parcel = scene.parcels().iter().find(|p| p.id == id).unwrap();
        deepest = deepest.max(-scene.aabb(parcel).min.z);
    }
    deepest
}

#[test]
fn a_falling_parcel_stops_at_the_floor_instead_of_sinking_in() {
    let with = floor_penetration_of_a_drop(EnvConfig::default().scene.physics.soft_ccd_prediction);
    let without = floor_penetration_of_a_drop(0.0);
    assert!(with < 0.01, "penetrated {with:.3} m with soft CCD");
    assert!(
        without > 0.02,
        "without soft CCD only {without:.3} m: the test drop is too slow"
    );
}
