//! Helpers shared by the simulator's integration tests.

#![allow(dead_code)]

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unload_sim::camera::Frame;
use unload_sim::physics::{Grip, PhysicsScene, SceneLayout};
use unload_sim::planner::Robot;
use unload_sim::{Action, EnvConfig, Observation, UnloadEnv};

/// A fresh environment with the embedded configs.
pub fn env() -> UnloadEnv {
    UnloadEnv::new(EnvConfig::default()).expect("the default environment builds")
}

/// The pixel nearest to where the world point `p` projects, if it lies in the image.
pub fn pixel_of(env: &UnloadEnv, p: [f32; 3]) -> Option<Action> {
    let (u, v) = env
        .camera()
        .project_observation(nalgebra::Point3::new(p[0], p[1], p[2]))?;
    let (u, v) = (u.floor(), v.floor());
    (u >= 0.0 && v >= 0.0 && u < 64.0 && v < 64.0).then_some(Action {
        channel: 0,
        u: u as u8,
        v: v as u8,
    })
}

/// A pixel seeing the floor.
pub fn floor_pixel(observation: &Observation) -> Action {
    let index = observation
        .segmentation
        .iter()
        .position(|&s| s == Frame::FLOOR)
        .expect("the floor is visible");
    Action::from_index(index)
}

/// The arm at rest and the scene of `seed` (not settled), outside an
/// environment, and its layout.
pub fn robot_and_scene(config: &EnvConfig, seed: u64) -> (Robot, PhysicsScene, SceneLayout) {
    let robot = Robot::new(&config.robot, &config.scene).unwrap();
    let layout = SceneLayout::generate(&config.scene, &mut ChaCha8Rng::seed_from_u64(seed));
    let base = &config.robot.base;
    let scene = PhysicsScene::new(
        &config.scene,
        &layout,
        robot.geometry(),
        Grip::new(&config.robot.tool, layout.family),
        (base.radius, base.height),
        &robot.poses(),
    );
    (robot, scene, layout)
}
