//! Masking the faces of failed picks: with `mask_failed` on, the observation after a pick
//! that failed leaves the face of that pick near its pixel out of the mask (and nothing
//! else that was in), while those pixels see what they saw; a successful pick brings
//! every face back, and a reset forgets; off, the failed face stays in.

use unload_sim::env::FAILED_RADIUS;
use unload_sim::env::Reach;
use unload_sim::seeds::held_out;
use unload_sim::{Action, EnvConfig, OBS_SIDE, Observation, SceneFamily, UnloadEnv};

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
    assert_eq!(
        result.observation.rgb, plain.rgb,
        "the key changes only the mask"
    );
    let gone = masked(&plain, &result.observation);
    assert!(
        gone.contains(&fails.index()),
        "the failed pixel is still in the mask"
    );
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
    let far = |p: usize, q: usize| {
        (p % OBS_SIDE).abs_diff(q % OBS_SIDE) > FAILED_RADIUS
            || (p / OBS_SIDE).abs_diff(q / OBS_SIDE) > FAILED_RADIUS
    };
    assert!(
        !gone.iter().any(|&p| far(p, fails.index())),
        "a pixel beyond the window is left out"
    );

    let holds = holding_pick(&mut on);
    let result = on.step(holds).unwrap();
    assert!(result.info.success, "{:?}", result.info.failure);
    let plain = off.step(holds).unwrap().observation;
    assert_eq!(
        result.observation.workspace_mask, plain.workspace_mask,
        "after a success a failed face is still left out"
    );
}

#[test]
fn a_reset_forgets_the_failed_faces() {
    let (mut on, mut off) = (mixed_env(true), mixed_env(false));
    let (first, fails) = failing_pick(&mut on, 0);
    off.reset(held_out(SceneFamily::MIXED, 0));
    let masked_on = on.step(fails).unwrap().observation;
    assert_ne!(
        masked_on.workspace_mask,
        off.step(fails).unwrap().observation.workspace_mask
    );
    let reset = on.reset(held_out(SceneFamily::MIXED, 0));
    assert_eq!(
        reset.workspace_mask, first.workspace_mask,
        "a reset forgets"
    );
}

#[test]
fn a_failed_face_that_left_comes_back_where_its_pixels_see_another_parcel() {
    let (mut on, mut off) = (mixed_env(true), mixed_env(false));
    let near = |p: usize, q: usize| {
        (p % OBS_SIDE).abs_diff(q % OBS_SIDE) <= FAILED_RADIUS
            && (p / OBS_SIDE).abs_diff(q / OBS_SIDE) <= FAILED_RADIUS
    };
    // A failed pick whose parcel the failure removed, with pixels of it near the pick
    // that see another parcel in W_I afterwards.
    let (index, fails) = (0..6)
        .find_map(|index| {
            let observation = off.reset(held_out(SceneFamily::MIXED, index));
            let mut order: Vec<usize> = (0..observation.workspace_mask.len())
                .filter(|&p| observation.workspace_mask[p])
                .collect();
            order.sort_by(|&a, &b| {
                let z = |p: usize| observation.point(Action::from_index(p))[2];
                z(b).total_cmp(&z(a))
            });
            order
                .into_iter()
                .take(300)
                .map(|p| Action::at(0, p))
                .find_map(|a| {
                    let result = off.clone().step(a).unwrap();
                    let parcel = observation.segmentation[a.index()];
                    let now = &result.observation;
                    let behind = (0..now.workspace_mask.len()).any(|p| {
                        observation.segmentation[p] == parcel
                            && near(p, a.index())
                            && now.workspace_mask[p]
                            && now.segmentation[p] >= 0
                    });
                    let gone = !now.segmentation.contains(&parcel);
                    (!result.info.success && gone && behind).then_some((index, a))
                })
        })
        .expect("a failed pick whose parcel the failure removed");
    on.reset(held_out(SceneFamily::MIXED, index));
    off.reset(held_out(SceneFamily::MIXED, index));
    let after = on.step(fails).unwrap().observation;
    let plain = off.step(fails).unwrap().observation;
    assert_eq!(after.workspace_mask, plain.workspace_mask);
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
