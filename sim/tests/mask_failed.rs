//! Masking the faces of failed picks: with `mask_failed` on, the observation after a pick
//! that failed leaves the face of that pick near its pixel out of the mask (and nothing
//! else that was in), a successful pick brings every face back, and a reset forgets; off,
//! the failed face stays in.

use unload_sim::env::Reach;
use unload_sim::seeds::held_out;
use unload_sim::{Action, EnvConfig, Observation, SceneFamily, UnloadEnv};

fn mixed_env(mask_failed: bool) -> UnloadEnv {
    let config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_mask_failed(mask_failed);
    UnloadEnv::new(config).expect("the mixed environment builds")
}

/// Held-out mixed wall `index`'s first observation and a front pick there that fails (the
/// first of its pixels in W_I, fewest cups sealing first, that fails on a copy).
fn failing_pick(env: &mut UnloadEnv, index: u64) -> (Observation, Action) {
    let observation = env.reset(held_out(SceneFamily::MIXED, index));
    let map = env.reach_map().unwrap();
    let mut faces: Vec<usize> = (0..map.pixels.len())
        .filter(|&p| observation.workspace_mask[p])
        .collect();
    faces.sort_by_key(|&p| (map.sealed[p], p));
    let fails = faces
        .into_iter()
        .map(|p| Action::at(0, p))
        .take(400)
        .find(|&a| !env.clone().step(a).unwrap().info.success)
        .expect("a front pick that fails");
    (observation, fails)
}

/// A front pick of the current observation where every cup seals.
fn holding_pick(env: &mut UnloadEnv) -> Action {
    let map = env.reach_map().unwrap();
    let p = (0..map.pixels.len())
        .find(|&p| map.pixels[p] == Reach::Pickable && map.sealed[p] == map.cups)
        .expect("a face pixel where every cup seals");
    Action::at(0, p)
}

fn masked(before: &Observation, after: &Observation) -> Vec<usize> {
    (0..before.workspace_mask.len())
        .filter(|&p| before.workspace_mask[p] && !after.workspace_mask[p])
        .collect()
}

#[test]
fn a_failed_pick_masks_its_face_until_a_pick_succeeds() {
    let (mut on, mut off) = (mixed_env(true), mixed_env(false));
    let (first, fails) = failing_pick(&mut on, 0);
    off.reset(held_out(SceneFamily::MIXED, 0));
    let result = on.step(fails).unwrap();
    assert!(!result.info.success, "{:?}", result.info.failure);
    let plain = off.step(fails).unwrap().observation;
    assert_eq!(result.observation.rgb, plain.rgb, "the key changes only the mask");
    let gone = masked(&plain, &result.observation);
    assert!(gone.contains(&fails.index()), "the failed pixel is still in the mask");
    let parcel = first.segmentation[fails.index()];
    let on_parcel = gone
        .iter()
        .filter(|&&p| first.segmentation[p] == parcel)
        .count();
    assert!(
        on_parcel >= 4 && on_parcel * 2 >= gone.len(),
        "of {} pixels left out, {on_parcel} lie on the failed parcel",
        gone.len()
    );
    let more: Vec<usize> = masked(&result.observation, &plain);
    assert!(more.is_empty(), "the key let {} pixels in", more.len());

    let holds = holding_pick(&mut on);
    let result = on.step(holds).unwrap();
    assert!(result.info.success, "{:?}", result.info.failure);
    let plain = off.step(holds).unwrap().observation;
    assert_eq!(
        result.observation.workspace_mask, plain.workspace_mask,
        "after a success a failed face is still left out"
    );

    on.step(fails).unwrap();
    let reset = on.reset(held_out(SceneFamily::MIXED, 0));
    assert_eq!(reset.workspace_mask, first.workspace_mask, "a reset forgets");
}

#[test]
fn without_the_key_a_failed_face_stays_in_the_mask() {
    let mut off = mixed_env(false);
    let (first, fails) = failing_pick(&mut off, 0);
    let after = off.step(fails).unwrap().observation;
    let parcel = first.segmentation[fails.index()];
    let still = (0..after.workspace_mask.len())
        .filter(|&p| first.workspace_mask[p] && after.segmentation[p] == parcel)
        .count();
    let kept = (0..after.workspace_mask.len())
        .filter(|&p| {
            first.workspace_mask[p] && after.segmentation[p] == parcel && after.workspace_mask[p]
        })
        .count();
    assert!(still >= 4 && kept == still, "{kept} of {still} pixels kept");
}
