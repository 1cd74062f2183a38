//! The scene families: every initial scene is at rest, generated from the seed alone, with
//! its own parcel count as the horizon; mixed walls are uneven and messy heaps deep and
//! turned; a heavy carton is lost from the cup; bad catalogues are clear errors.

mod common;

use unload_sim::config::SceneConfig;
use unload_sim::physics::SceneLayout;
use unload_sim::policy::{SafeRandomPolicy, ScriptedPolicy};
use unload_sim::rollout::run_episode;
use unload_sim::{EnvConfig, SceneFamily, UnloadEnv};

const SCENE: &str = include_str!("../../assets/scene.toml");
const FAMILIES: [SceneFamily; 3] = [SceneFamily::PAPER, SceneFamily::MIXED, SceneFamily::MESSY];

fn layout(family: SceneFamily, seed: u64) -> SceneLayout {
    use rand::SeedableRng;
    let config = EnvConfig::default().with_scene(family);
    SceneLayout::generate(
        &config.scene,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
    )
}

#[test]
fn every_family_starts_at_rest() {
    for family in FAMILIES {
        let config = EnvConfig::default().with_scene(family);
        for seed in 0..3 {
            let (_, mut scene, _) = common::robot_and_scene(&config, seed);
            scene.settle();
            let start: Vec<_> = scene
                .parcels()
                .iter()
                .map(|p| (p.id, scene.center(p.id).unwrap()))
                .collect();
            for _ in 0..(2.0 / scene.dt()).ceil() as usize {
                scene.step();
            }
            for (id, c) in start {
                let moved = scene.center(id).unwrap().distance(c);
                assert!(
                    moved <= 0.01,
                    "{family:?} seed {seed}: parcel {id} moved {moved:.4} m in 2 s"
                );
            }
        }
    }
}

#[test]
fn scenes_come_from_the_seed_alone_and_vary_between_seeds() {
    for family in [SceneFamily::MIXED, SceneFamily::MESSY] {
        assert_eq!(layout(family, 5), layout(family, 5), "{family:?}");
        let counts: Vec<usize> = (0..6)
            .map(|seed| layout(family, seed).parcels.len())
            .collect();
        assert!(
            counts.iter().any(|&n| n != counts[0]),
            "{family:?}: always {counts:?} parcels"
        );
        assert!(
            counts.iter().all(|&n| n >= 8),
            "{family:?}: {counts:?} parcels"
        );
        let masses: Vec<f32> = (0..6)
            .flat_map(|s| layout(family, s).parcels)
            .map(|p| p.mass)
            .collect();
        let heaviest = masses.iter().copied().fold(0.0, f32::max);
        let lightest = masses.iter().copied().fold(f32::INFINITY, f32::min);
        assert!(
            lightest < 1.0 && heaviest > 10.0,
            "{family:?}: masses {lightest}..{heaviest} kg"
        );
    }
}

#[test]
fn mixed_walls_are_uneven_and_messy_heaps_deep_and_turned() {
    // The wall's skyline: the highest top in each 10 cm slice along y.
    let spread = |l: &SceneLayout| {
        let mut slices = [f32::NEG_INFINITY; 16];
        for p in &l.parcels {
            let slice = (((p.center[1] + 0.805) / 0.1) as usize).min(15);
            slices[slice] = slices[slice].max(p.center[2] + p.half_extents[2]);
        }
        let seen = slices.iter().copied().filter(|t| t.is_finite());
        let (low, high) = seen.fold((f32::INFINITY, 0.0f32), |(l, h), t| (l.min(t), h.max(t)));
        high - low
    };
    assert!(
        spread(&layout(SceneFamily::PAPER, 1)) < 0.02,
        "the paper wall is flat on top"
    );
    for seed in 0..3 {
        let s = spread(&layout(SceneFamily::MIXED, seed));
        assert!(
            s > 0.1,
            "mixed seed {seed}: the skyline varies by only {s:.3} m"
        );
    }
    let (mut deep, mut turned) = (0, 0);
    let mut env = UnloadEnv::new(EnvConfig::default().with_scene(SceneFamily::MESSY)).unwrap();
    for seed in 0..6 {
        env.reset(seed);
        let scene = env.scene().unwrap();
        let boxes: Vec<_> = scene.parcels().iter().map(|p| scene.aabb(p)).collect();
        // Two deep: a parcel stands behind another that hides part of it from the front.
        let behind = boxes.iter().any(|a| {
            boxes.iter().any(|b| {
                let overlap = |i: usize| a.max[i].min(b.max[i]) - a.min[i].max(b.min[i]);
                b.min.x >= a.max.x - 0.02 && overlap(1) > 0.1 && overlap(2) > 0.1
            })
        });
        deep += usize::from(behind);
        turned += scene
            .parcels()
            .iter()
            .filter(|p| {
                let up = scene.pose(p).rotation * rapier3d::math::Vector::Z;
                let angle = (scene.pose(p).rotation.w.abs().min(1.0).acos() * 2.0).to_degrees();
                up.z < 0.996 || angle > 5.0
            })
            .count();
    }
    assert!(
        deep >= 3,
        "only {deep} of 6 messy heaps are two deep anywhere"
    );
    assert!(
        turned >= 10,
        "only {turned} turned or leaning cartons in 6 messy heaps"
    );
}

#[test]
fn the_horizon_and_the_rates_count_the_episode_s_own_parcels() {
    let mut env = UnloadEnv::new(EnvConfig::default().with_scene(SceneFamily::MIXED)).unwrap();
    for seed in 0..2 {
        let mut start = 0;
        let mut policy = SafeRandomPolicy::new(seed);
        let summary = run_episode(&mut env, &mut policy, seed, |env, step| {
            if step.is_none() {
                start = env.scene().unwrap().parcels().len();
            }
            Ok(())
        })
        .unwrap();
        assert_eq!(summary.family, SceneFamily::MIXED);
        assert!(start > 0 && start != 42, "{start} parcels");
        assert_eq!(summary.parcels, start, "{summary:?}");
        assert_eq!(summary.pick_rate, summary.picks as f32 / start as f32);
        assert_eq!(
            summary.out_of_workspace_rate,
            summary.out_of_workspace as f32 / start as f32
        );
    }
}

#[test]
fn generated_cartons_never_start_inside_each_other() {
    use rapier3d::math::{Pose, Rot3, Vector};
    use rapier3d::parry::query::intersection_test;
    use rapier3d::parry::shape::Cuboid;
    for family in [SceneFamily::MIXED, SceneFamily::MESSY] {
        for seed in 0..4 {
            let parcels = layout(family, seed).parcels;
            let solid = |p: &unload_sim::physics::ParcelSpawn| {
                let [x, y, z, w] = p.rotation;
                let pose = Pose::from_parts(Vector::from(p.center), Rot3::from_xyzw(x, y, z, w));
                // Shrunk by 1 mm: touching is allowed, overlapping is not.
                (
                    pose,
                    Cuboid::new(Vector::from(p.half_extents) - Vector::splat(0.001)),
                )
            };
            for (i, a) in parcels.iter().enumerate() {
                let (pa, ca) = solid(a);
                assert!(
                    pa.translation.z - a.half_extents[2] >= -1e-4,
                    "{family:?} {seed}: {a:?} under the floor"
                );
                for b in &parcels[i + 1..] {
                    let (pb, cb) = solid(b);
                    let hit = intersection_test(&pa, &ca, &pb, &cb).unwrap().intersecting;
                    assert!(
                        !hit,
                        "{family:?} seed {seed}: parcels {} and {} overlap",
                        a.id, b.id
                    );
                }
            }
        }
    }
}

#[test]
fn a_carton_heavier_than_the_grip_holds_is_lost_from_the_cup() {
    let scripted_episode = |density: f32| {
        let mut config = EnvConfig::default().with_scene(SceneFamily::MIXED);
        config.scene.cartons.density = [density, density];
        let mut env = UnloadEnv::new(config.clone()).unwrap();
        let mut policy = ScriptedPolicy::new(config.episode.scripted.clone());
        run_episode(&mut env, &mut policy, 4, |_, _| Ok(())).unwrap()
    };
    let lost = |s: &unload_sim::EpisodeSummary| {
        s.failures
            .iter()
            .filter(|(kind, _)| kind.contains("lost from the cup"))
            .map(|(_, n)| n)
            .sum::<usize>()
    };
    let light = scripted_episode(20.0);
    assert!(
        light.picks > 0 && lost(&light) == 0,
        "light cartons: {light:?}"
    );
    // The smallest carton of the catalogue at this density weighs 90 kg.
    let heavy = scripted_episode(20_000.0);
    assert!(
        heavy.picks == 0 && lost(&heavy) > 0,
        "heavy cartons: {heavy:?}"
    );
}

#[test]
fn bad_families_and_catalogues_are_errors_that_name_the_key() {
    let mixed = SCENE.replacen("family = \"paper\"", "family = \"mixed\"", 1);
    for (from, to, expected) in [
        ("family = \"mixed\"", "family = \"tidy\"", "family"),
        (
            "[0.20, 0.15, 0.15]",
            "[0.20, -0.15, 0.15]",
            "cartons.sizes[0]",
        ),
        ("[0.20, 0.15, 0.15]", "[2.0, 1.9, 1.8]", "cartons.sizes[0]"),
        (
            "density = [20.0, 240.0]",
            "density = [-20.0, 240.0]",
            "cartons.density",
        ),
        (
            "density = [20.0, 240.0]",
            "density = [240.0, 20.0]",
            "cartons.density",
        ),
        ("white = 0.2", "white = 1.5", "cartons.white"),
        ("[0.20, 0.15, 0.15]", "[0.20, 0.15, 0.02]", "at least"),
        ("setback = 0.04", "setback = 0.9", "cartons.setback"),
        ("gap = [0.002, 0.03]", "gap = [0.002, 0.9]", "cartons.gap"),
    ] {
        assert!(mixed.contains(from), "{from}");
        let error = SceneConfig::from_toml_str(&mixed.replacen(from, to, 1)).unwrap_err();
        let message = format!("{error:#}");
        assert!(message.contains(expected), "{to}: {message}");
    }
}

#[test]
fn generated_scenes_settle_where_they_were_placed() {
    // A mixed wall stands and a messy heap slumps a little: few cartons move far, and
    // none is thrown clear of it.
    let config = EnvConfig::default();
    let (wall, heap) = (config.scene.region().front, config.scene.cartons.heap_x[0]);
    for (family, front, share, reach) in [
        (SceneFamily::MIXED, wall, 0.1, 0.3),
        (SceneFamily::MESSY, heap, 0.1, 0.5),
    ] {
        let config = EnvConfig::default().with_scene(family);
        let (mut fell, mut all) = (0, 0);
        for seed in 0..10 {
            let (_, mut scene, layout) = common::robot_and_scene(&config, seed);
            scene.settle();
            all += layout.parcels.len();
            for p in &layout.parcels {
                let start = rapier3d::math::Vector::from(p.center);
                let now = scene.center(p.id).unwrap();
                fell += usize::from(now.distance(start) > 0.3);
                assert!(
                    now.x > front - reach,
                    "{family:?} seed {seed}: carton {} thrown to {now:?}",
                    p.id
                );
            }
        }
        assert!(
            (fell as f64) <= share * all as f64,
            "{family:?}: {fell} of {all} cartons fell more than 0.3 m while settling"
        );
    }
}

#[test]
fn no_initial_scene_loses_more_than_a_tenth_of_its_cartons_and_redraws_come_from_the_seed() {
    use unload_sim::env::MAX_SETTLE_LOSS;
    for family in [SceneFamily::MIXED, SceneFamily::MESSY] {
        let census =
            unload_sim::census::census(&EnvConfig::default(), family, 100, |_| {}).unwrap();
        assert_eq!(census.over_bar, 0, "{census:?}");
        assert!(census.worst_share <= MAX_SETTLE_LOSS, "{census:?}");
    }
    // Held-out mixed seeds 0..100 redraw a few scenes; a redrawn one is the same each time.
    let mut env = UnloadEnv::new(EnvConfig::default().with_scene(SceneFamily::MIXED)).unwrap();
    let redrawn = (0..100)
        .map(|i| unload_sim::seeds::held_out(SceneFamily::MIXED, i))
        .find(|&seed| {
            env.reset(seed);
            env.summary().generator_retries > 0
        })
        .expect("some held-out mixed scene is redrawn");
    // (Observations hold NaN points off the scene: compare the scenes' boxes.)
    let boxes = |env: &UnloadEnv| format!("{:?}", env.scene().unwrap().scene_boxes());
    env.reset(redrawn);
    let (summary, first) = (env.summary().clone(), boxes(&env));
    env.reset(redrawn);
    assert_eq!(env.summary(), &summary);
    assert!(
        boxes(&env) == first,
        "seed {redrawn}: the redrawn scene differs"
    );
}
