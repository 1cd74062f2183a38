//! The face-centre aim: on the pickable front-face pixels of held-out mixed walls, moving
//! a front pick to the centre of the face the observation shows there seals more of the
//! pad's cups (the simulator's own count at the aimed pixel), mostly on the same parcel,
//! lands where its own aim stays, and is taken through the reach check only where the
//! episode has it on.

use unload_sim::env::{Reach, face_centre};
use unload_sim::seeds::held_out;
use unload_sim::{Action, EnvConfig, PickAim, SceneFamily, UnloadEnv};

fn mixed_env(aim: PickAim) -> UnloadEnv {
    let config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_reach_check(true)
        .with_aim(aim);
    UnloadEnv::new(config).expect("the mixed environment builds")
}

/// One pickable front-face pixel of a held-out mixed wall and its face-centre aim.
struct Row {
    sealed: usize,
    sealed_at_aim: usize,
    same_parcel: bool,
    aim_stays: bool,
}

fn front_face_pixels() -> Vec<Row> {
    let mut env = mixed_env(PickAim::FaceCentre);
    let mut rows = Vec::new();
    for i in 0..3 {
        let observation = env.reset(held_out(SceneFamily::MIXED, i));
        let map = env.reach_map().unwrap();
        for (p, reach) in map.pixels.iter().enumerate() {
            if *reach == Reach::Pickable {
                let action = Action::at(0, p);
                let aimed = face_centre(&observation, action);
                rows.push(Row {
                    sealed: map.sealed[p],
                    sealed_at_aim: map.sealed[aimed.index()],
                    same_parcel: observation.segmentation[aimed.index()]
                        == observation.segmentation[p],
                    aim_stays: face_centre(&observation, aimed) == aimed,
                });
            }
        }
    }
    assert!(rows.len() > 3000, "only {} front-face pixels", rows.len());
    rows
}

#[test]
fn the_face_centre_seals_more_cups_on_the_same_parcel() {
    let rows = front_face_pixels();
    let n = rows.len() as f32;
    let before = rows.iter().map(|r| r.sealed).sum::<usize>() as f32 / n;
    let after = rows.iter().map(|r| r.sealed_at_aim).sum::<usize>() as f32 / n;
    eprintln!("cups sealed {before:.2} -> {after:.2} over {n} pixels");
    assert!(
        after >= before + 2.0,
        "the aim sealed {after:.2} cups per pick against {before:.2} where aimed"
    );
    let moved_off = rows.iter().filter(|r| !r.same_parcel).count();
    let lost = rows
        .iter()
        .filter(|r| r.sealed > 0 && r.sealed_at_aim == 0)
        .count();
    eprintln!("moved off the parcel {moved_off}, off every cup {lost}");
    assert!(
        moved_off * 100 <= 15 * rows.len(),
        "the aim moved {moved_off} of {} picks onto another parcel",
        rows.len()
    );
    assert!(
        lost * 100 <= rows.len(),
        "the aim moved {lost} of {} picks off every cup",
        rows.len()
    );
}

#[test]
fn the_face_centre_is_its_own_aim() {
    let rows = front_face_pixels();
    let stays = rows.iter().filter(|r| r.aim_stays).count();
    eprintln!("aim stays at {stays} of {}", rows.len());
    assert!(
        stays * 100 >= 90 * rows.len(),
        "the aim of an aim moved again at {} of {} pixels",
        rows.len() - stays,
        rows.len()
    );
}

#[test]
fn the_reach_check_takes_the_face_centre_only_where_the_episode_has_it() {
    let mut env = mixed_env(PickAim::FaceCentre);
    let observation = env.reset(held_out(SceneFamily::MIXED, 0));
    let moved = (0..observation.workspace_mask.len())
        .filter(|&p| observation.workspace_mask[p])
        .map(|p| Action::at(0, p))
        .find(|&a| face_centre(&observation, a) != a)
        .expect("some pixel of the wall lies off its face's centre");
    let mut check = env.reach_check();
    let taken = check.first_reachable(&observation, [moved]);
    assert_eq!(taken, Some(face_centre(&observation, moved)));

    let mut check = mixed_env(PickAim::None).reach_check();
    assert_eq!(check.first_reachable(&observation, [moved]), Some(moved));
}

#[test]
fn the_face_centre_leaves_a_pixel_outside_the_workspace() {
    let mut env = mixed_env(PickAim::FaceCentre);
    let observation = env.reset(held_out(SceneFamily::MIXED, 1));
    let outside = (0..observation.workspace_mask.len())
        .find(|&p| !observation.workspace_mask[p])
        .expect("the floor lies outside W_I");
    let action = Action::at(2, outside);
    assert_eq!(face_centre(&observation, action), action);
}
