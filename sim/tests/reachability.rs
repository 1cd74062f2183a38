//! The reachability map of the initial wall: every front-face pixel inside W_I is
//! pickable, except in the reach holes this test names; the reach check refuses only
//! picks that fail unreachable, and the heuristic with it on passes over them.

mod common;

use unload_sim::env::Reach;

/// The known reach holes of a side pick on the initial wall, by the pick point.
fn named_hole(p: &[f32]) -> Option<&'static str> {
    let (y, z) = (p[1], p[2]);
    if (z < 0.17 && !(-0.72..0.65).contains(&y)) || (z < 0.2 && y < -0.8) {
        // The outermost pixels of the bottom corners: the contact is reached with the cup
        // tilted down 30..40 degrees, but no posture continues from there along the line
        // to post-pick without a link under the floor (at the right edge, y < -0.8, up to
        // z = 0.2).
        Some("bottom corners, outer edge: the post-pick line meets the floor")
    } else if y < -0.7 && z > 1.7 {
        Some("top row, right corner: beyond the reach")
    } else {
        None
    }
}

#[test]
fn every_front_face_pixel_of_the_initial_wall_is_pickable_but_the_named_holes() {
    let mut env = common::env();
    let dir = std::env::temp_dir().join(format!("unload-reach-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for seed in 0..5 {
        let observation = env.reset(seed);
        let map = env.reach_map().unwrap();
        let (faces, pickable, _) = map.counts();
        assert!(faces > 2000, "seed {seed}: only {faces} front-face pixels");
        assert!(
            pickable as f32 >= 0.98 * faces as f32,
            "seed {seed}: {pickable} of {faces} pickable"
        );
        for (i, reach) in map.pixels.iter().enumerate() {
            if let Reach::Unreachable(why) = reach {
                let p = &observation.xyz[3 * i..3 * i + 3];
                assert!(
                    named_hole(p).is_some(),
                    "seed {seed}: pixel ({}, {}) at {p:?} is not pickable: {why}",
                    i % 64,
                    i / 64
                );
            }
        }
        let path = dir.join(format!("reach_seed{seed}.png"));
        map.save_png(&path).unwrap();
        let image = image::open(&path).unwrap();
        assert_eq!((image.width(), image.height()), (256, 256));
    }
}

#[test]
fn the_map_shows_where_on_a_face_the_pad_seals_and_the_paper_cup_seals_anywhere() {
    use unload_sim::{EnvConfig, SceneFamily, UnloadEnv};
    let mut env = common::env();
    env.reset(0);
    let map = env.reach_map().unwrap();
    let (_, pickable, _) = map.counts();
    assert_eq!(map.cups, 1);
    assert_eq!(map.sealing(), (pickable, pickable));

    let family = SceneFamily::MIXED;
    let mut env = UnloadEnv::new(EnvConfig::default().with_scene(family)).unwrap();
    env.reset(unload_sim::seeds::held_out(family, 0));
    let map = env.reach_map().unwrap();
    let (_, pickable, _) = map.counts();
    let (sealing, all_cups) = map.sealing();
    assert_eq!(map.cups, 16);
    // Aimed at a face's middle every cup seals; near its edges and corners only a few.
    let few = map
        .pixels
        .iter()
        .zip(&map.sealed)
        .filter(|(r, n)| **r == Reach::Pickable && (1..=4).contains(*n))
        .count();
    assert!(sealing <= pickable, "{sealing} of {pickable}");
    assert!(
        0 < all_cups && all_cups < sealing,
        "{all_cups} of {sealing}"
    );
    assert!(few > 0, "no pickable pixel seals 1-4 cups");
}

fn messy_env(reach_check: bool) -> unload_sim::UnloadEnv {
    use unload_sim::{Approach, EnvConfig, SceneFamily};
    let config = EnvConfig::default()
        .with_scene(SceneFamily::MESSY)
        .with_approaches(Approach::ALL.to_vec())
        .with_reach_check(reach_check);
    unload_sim::UnloadEnv::new(config).unwrap()
}

#[test]
fn a_pick_the_reach_check_refuses_fails_unreachable_and_one_it_passes_plans() {
    use unload_sim::{Action, SceneFamily, seeds::held_out};
    let mut env = messy_env(true);
    let seed = held_out(SceneFamily::MESSY, 0);
    let observation = env.reset(seed);
    let mut check = env.reach_check();
    // A pixel outside the image or a channel the episode lacks is refused, not a panic.
    assert!(!check.reachable(
        &observation,
        Action {
            channel: 0,
            u: 200,
            v: 200
        }
    ));
    assert!(!check.reachable(&observation, Action::at(3, 100)));
    let in_wi = |i: usize| observation.workspace_mask[i];
    // Front and top (channels 0 and 1): no normal to be missing.
    let verdicts: Vec<(Action, bool)> = (0..2)
        .flat_map(|c| {
            (0..64 * 64)
                .step_by(7)
                .filter(|&i| in_wi(i))
                .map(move |i| Action::at(c, i))
        })
        .map(|a| (a, check.reachable(&observation, a)))
        .collect();
    let refused: Vec<Action> = verdicts
        .iter()
        .filter(|(_, ok)| !ok)
        .map(|(a, _)| *a)
        .collect();
    let passed = verdicts.len() - refused.len();
    assert!(
        !refused.is_empty() && passed > 0,
        "{} refused, {passed} passed of {}",
        refused.len(),
        verdicts.len()
    );
    // Picks the check refuses fail in the simulator before the arm moves.
    for &action in refused.iter().step_by((refused.len() / 5).max(1)).take(5) {
        env.reset(seed);
        let info = env.step(action).unwrap().info;
        let failure = info.failure.clone().unwrap_or_default();
        assert!(
            !info.success && failure.contains("unreachable"),
            "refused {action:?} did: {info:?}"
        );
    }
}

#[test]
fn the_heuristic_with_the_reach_check_passes_over_picks_the_arm_cannot_reach() {
    use unload_sim::policy::HeuristicPolicy;
    use unload_sim::{Approach, Policy, SceneFamily, seeds::held_out};
    let mut env = messy_env(true);
    let mut check = env.reach_check();
    let mut passed_over = 0;
    for i in 0..3 {
        let mut observation = env.reset(held_out(SceneFamily::MESSY, i));
        let mut checked = HeuristicPolicy::new(&Approach::ALL);
        while !env.is_done() {
            let plain = checked.act(&observation);
            let taken = checked.act_in(&env, &observation);
            if !check.reachable(&observation, plain) {
                // Kept only when no other candidate within the budget passes.
                if taken != plain {
                    passed_over += 1;
                    assert!(
                        check.reachable(&observation, taken),
                        "took a refused {taken:?}"
                    );
                }
            } else {
                assert_eq!(
                    taken,
                    plain,
                    "decision {}: passed over a reachable pick",
                    env.t()
                );
            }
            observation = env.step(taken).unwrap().observation;
        }
    }
    assert!(
        passed_over > 0,
        "no decision of 3 episodes passed over a refused first choice"
    );
}

#[test]
fn fitting_the_approach_refuses_front_and_top_picks_on_the_other_faces_only() {
    use unload_sim::{Action, SceneFamily, seeds::held_out};
    let plain_env = messy_env(true);
    let fitted_env =
        unload_sim::UnloadEnv::new(plain_env.config().clone().with_fit_approach(true)).unwrap();
    let mut env = messy_env(true);
    let observation = env.reset(held_out(SceneFamily::MESSY, 0));
    let (mut plain, mut fitted) = (plain_env.reach_check(), fitted_env.reach_check());
    let pixels: Vec<usize> = (0..64 * 64)
        .step_by(5)
        .filter(|&i| observation.workspace_mask[i])
        .collect();
    let mut refused = [0; 3];
    for &i in &pixels {
        let verdict = |check: &mut unload_sim::env::ReachCheck, c: usize| {
            check.reachable(&observation, Action::at(c, i))
        };
        let fits: Vec<bool> = (0..3).map(|c| verdict(&mut fitted, c)).collect();
        for c in 0..3 {
            let passes = verdict(&mut plain, c);
            assert!(passes || !fits[c], "fitting passed a refused pick");
            refused[c] += usize::from(passes && !fits[c]);
        }
        assert!(
            !(fits[0] && fits[1]),
            "pixel {i} fits both the front and the top"
        );
    }
    assert!(
        refused[0] > 0 && refused[1] > 0,
        "refused per channel: {refused:?}"
    );
    assert_eq!(refused[2], 0, "the normal approach fits every face");
    let error = unload_sim::EnvConfig::default()
        .with_fit_approach(true)
        .validate()
        .unwrap_err();
    assert!(
        format!("{error:#}").contains("needs reach_check = true"),
        "{error:#}"
    );
}
