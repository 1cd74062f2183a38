//! Picking among face centres: with `mask_centres` on, the pick mask keeps one pixel per
//! face the observation shows (the heuristic's candidates), inside W_I, and the observation's W_I mask is unchanged;
//! with no face in sight it is W_I itself; off, it is W_I.

use std::collections::BTreeSet;

use unload_sim::env::face_centres;
use unload_sim::policy::{HeuristicPolicy, SafeRandomPolicy};
use unload_sim::seeds::held_out;
use unload_sim::{Approach, EnvConfig, NUM_ACTIONS, Observation, Policy, SceneFamily, UnloadEnv};

fn mixed_env(mask_centres: bool) -> UnloadEnv {
    let config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_approaches(vec![Approach::Front, Approach::Top, Approach::Normal])
        .with_mask_centres(mask_centres);
    UnloadEnv::new(config).expect("the mixed environment builds")
}

/// The parcels whose faces some pixel of W_I sees.
fn parcels_in_sight(observation: &Observation) -> usize {
    (0..NUM_ACTIONS)
        .filter(|&i| observation.workspace_mask[i] && observation.segmentation[i] >= 0)
        .map(|i| observation.segmentation[i])
        .collect::<BTreeSet<_>>()
        .len()
}

#[test]
fn the_pick_mask_keeps_about_one_pixel_per_face_inside_w_i() {
    for index in 0..3 {
        let (mut on, mut off) = (mixed_env(true), mixed_env(false));
        let seed = held_out(SceneFamily::MIXED, index);
        let observation = on.reset(seed);
        assert_eq!(off.reset(seed).workspace_mask, observation.workspace_mask);
        assert_eq!(off.pick_mask(&observation), observation.workspace_mask);
        let mask = on.pick_mask(&observation);
        let centres: Vec<usize> = (0..NUM_ACTIONS).filter(|&i| mask[i]).collect();
        assert!(
            centres.iter().all(|&i| observation.workspace_mask[i]),
            "wall {index}: a centre outside W_I"
        );
        // One pixel per face: the heuristic's candidates (with every approach, every face
        // has one), each at its face's centre.
        let heuristic = HeuristicPolicy::new(&[Approach::Front, Approach::Top, Approach::Normal]);
        let candidates: BTreeSet<usize> = heuristic
            .ranked(&observation)
            .iter()
            .map(|a| a.index())
            .collect();
        assert_eq!(
            centres.iter().copied().collect::<BTreeSet<_>>(),
            candidates,
            "wall {index}"
        );
        // Each carton in sight shows a front face, a top face or both.
        let parcels = parcels_in_sight(&observation);
        assert!(
            (parcels / 2..=3 * parcels).contains(&centres.len()),
            "wall {index}: {} centres for {parcels} parcels in sight",
            centres.len()
        );
    }
}

#[test]
fn with_no_face_in_sight_the_pick_mask_is_w_i() {
    // Points seen nowhere: every pixel of W_I is a face of its own, under the fewest.
    let mut workspace_mask = vec![false; NUM_ACTIONS];
    for i in (0..NUM_ACTIONS).step_by(7) {
        workspace_mask[i] = true;
    }
    let observation = Observation {
        rgb: vec![0; 3 * NUM_ACTIONS],
        xyz: vec![f32::NAN; 3 * NUM_ACTIONS],
        workspace_mask: workspace_mask.clone(),
        segmentation: vec![-2; NUM_ACTIONS],
    };
    assert_eq!(face_centres(&observation), workspace_mask);
}

#[test]
fn the_random_policy_draws_in_the_pick_mask() {
    let env = &mut mixed_env(true);
    let observation = env.reset(held_out(SceneFamily::MIXED, 0));
    let mask = env.pick_mask(&observation);
    let mut policy = SafeRandomPolicy::over(0, 3);
    for _ in 0..50 {
        let action = policy.act_in(env, &observation);
        assert!(mask[action.index()], "{action:?} outside the pick mask");
    }
}
