//! The seal aim: on the pickable front-face pixels of held-out mixed walls, the cups it
//! estimates from the observation rarely exceed by more than 2 what the simulator's own
//! rule seals, and moving a front pick to its aim seals more cups (counted at the aimed
//! pixel, planned or not), and the aim is taken through the reach check only where the episode
//! has it on.

use unload_sim::env::Reach;
use unload_sim::seeds::held_out;
use unload_sim::{Action, EnvConfig, PickAim, SceneFamily, UnloadEnv};

/// Cups of the generated families' pad (assets/robot.toml).
const CUPS: usize = 16;

fn mixed_env() -> UnloadEnv {
    let config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_reach_check(true)
        .with_aim(PickAim::Seal);
    UnloadEnv::new(config).expect("the mixed environment builds")
}

/// Per pickable front-face pixel of held-out mixed walls 0..3: the cups the simulator
/// seals there, the cups the estimate says, and the cups the simulator seals at its aim.
fn front_face_pixels() -> Vec<(usize, usize, usize)> {
    let mut env = mixed_env();
    let aim = env.seal_aim();
    let mut rows = Vec::new();
    for i in 0..3 {
        let observation = env.reset(held_out(SceneFamily::MIXED, i));
        let map = env.reach_map().unwrap();
        assert_eq!(map.cups, CUPS);
        for (p, reach) in map.pixels.iter().enumerate() {
            if *reach == Reach::Pickable {
                let action = Action::at(0, p);
                let aimed = aim.aim(&observation, action);
                assert_eq!(aimed.channel, 0, "the aim keeps the approach");
                rows.push((
                    map.sealed[p],
                    aim.sealed(&observation, action),
                    map.sealed[aimed.index()],
                ));
            }
        }
    }
    assert!(rows.len() > 3000, "only {} front-face pixels", rows.len());
    rows
}

#[test]
fn the_estimate_rarely_promises_cups_the_face_does_not_seal() {
    let rows = front_face_pixels();
    let over = rows
        .iter()
        .filter(|(truth, est, _)| *est > truth + 2)
        .count();
    assert!(
        over * 100 <= 3 * rows.len(),
        "{over} of {} pixels estimated at 3+ cups more than seal",
        rows.len()
    );
    let full = rows.iter().filter(|(_, est, _)| *est == CUPS).count();
    assert!(full > 0, "the estimate never sees a whole pad sealing");
}

#[test]
fn moving_a_front_pick_to_its_aim_seals_more_cups() {
    let rows = front_face_pixels();
    let n = rows.len() as f32;
    let before = rows.iter().map(|r| r.0).sum::<usize>() as f32 / n;
    let after = rows.iter().map(|r| r.2).sum::<usize>() as f32 / n;
    assert!(
        after >= before + 2.0,
        "the aim sealed {after:.2} cups per pick against {before:.2} where aimed"
    );
    let lost = rows.iter().filter(|(t, _, a)| *t > 0 && *a == 0).count();
    assert!(
        lost * 100 <= rows.len(),
        "the aim moved {lost} of {} picks off every cup",
        rows.len()
    );
}

#[test]
fn the_reach_check_takes_the_aim_only_where_the_episode_has_it_on() {
    let mut env = mixed_env();
    let observation = env.reset(held_out(SceneFamily::MIXED, 0));
    let aim = env.seal_aim();
    let moved = (0..observation.workspace_mask.len())
        .filter(|&p| observation.workspace_mask[p])
        .map(|p| Action::at(0, p))
        .find(|&a| aim.aim(&observation, a) != a)
        .expect("some pixel of the wall has a better aim");
    let mut check = env.reach_check();
    let taken = check.first_reachable(&observation, [moved]);
    assert_eq!(taken, Some(aim.aim(&observation, moved)));

    let config = env.config().clone().with_aim(PickAim::None);
    let plain = UnloadEnv::new(config).unwrap();
    let mut check = plain.reach_check();
    assert_eq!(check.first_reachable(&observation, [moved]), Some(moved));
}

#[test]
fn the_seal_aim_without_the_reach_check_is_an_error_that_names_both() {
    let config = EnvConfig::default().with_aim(PickAim::Seal);
    let error = UnloadEnv::new(config).err().expect("refused").to_string();
    assert!(
        error.contains("aim = \"seal\"") && error.contains("reach_check"),
        "{error}"
    );
}
