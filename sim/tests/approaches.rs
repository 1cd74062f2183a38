//! The approaches as channels of the action: the surface normal the observation gives,
//! a top pick lifting a carton off a heap, a pick along the normal of a front face, and
//! the errors of a channel or an approach list the episode does not have, and the picture
//! of a pick with its sealed cups.

mod common;

use unload_sim::config::EpisodeConfig;
use unload_sim::seeds::held_out;
use unload_sim::{Action, Approach, EnvConfig, SceneFamily, UnloadEnv};

fn env_with(family: SceneFamily, approaches: &[Approach]) -> UnloadEnv {
    let config = EnvConfig::default()
        .with_scene(family)
        .with_approaches(approaches.to_vec());
    UnloadEnv::new(config).unwrap()
}

#[test]
fn the_observation_gives_a_front_face_and_the_floor_their_normals() {
    let mut env = env_with(SceneFamily::PAPER, &[Approach::Front]);
    let observation = env.reset(0);
    let camera = env.camera().position().into();
    let normal_at = |pixel: usize| observation.surface_normal(pixel, camera).unwrap();
    // The middle of the paper wall's front faces faces the robot (-x); the floor, up.
    let face = 32 * 64 + 32;
    assert!(observation.segmentation[face] >= 0);
    let n = normal_at(face);
    assert!(n.x < -0.95, "front face normal {n:?}");
    // The nearest floor pixel among floor pixels (far off, the floor's points lie more
    // than 0.1 m apart and count as separate surfaces).
    let floor = (65..observation.segmentation.len() - 65)
        .filter(|&i| {
            [i, i - 1, i + 1, i - 64, i + 64]
                .iter()
                .all(|&j| observation.segmentation[j] == -1)
        })
        .min_by(|&a, &b| observation.xyz[3 * a].total_cmp(&observation.xyz[3 * b]))
        .expect("a floor pixel among floor pixels");
    let n = normal_at(floor);
    assert!(n.z > 0.95, "floor normal {n:?}");
    // A pixel that sees nothing has no normal.
    let mut blind = observation.clone();
    blind.xyz[3 * face..3 * face + 3].fill(f32::NAN);
    assert!(blind.surface_normal(face, camera).is_none());
}

#[test]
fn a_top_pick_lifts_a_carton_off_a_messy_heap_where_the_front_pick_cannot() {
    let approaches = [Approach::Front, Approach::Top];
    let mut env = env_with(SceneFamily::MESSY, &approaches);
    // The first held-out heaps with a carton that the top approach takes off its top
    // face's middle and the front approach does not take at the same pixel.
    let mut found = None;
    'seeds: for index in 0..6 {
        let seed = held_out(SceneFamily::MESSY, index);
        let observation = env.reset(seed);
        let scene = env.scene().unwrap();
        for parcel in scene.parcels() {
            let top = scene.aabb(parcel).max.z;
            let pixels: Vec<usize> = (0..observation.segmentation.len())
                .filter(|&i| {
                    observation.segmentation[i] == parcel.id as i32
                        && observation.workspace_mask[i]
                        && (observation.xyz[3 * i + 2] - top).abs() < 0.01
                })
                .collect();
            if pixels.len() < 6 {
                continue;
            }
            let pixel = pixels[pixels.len() / 2];
            let mut front = env.clone();
            let front_pick = front.step(Action::at(0, pixel)).unwrap().info;
            let mut top_env = env.clone();
            let top_pick = top_env.step(Action::at(1, pixel)).unwrap().info;
            assert_eq!(top_pick.approach, Approach::Top);
            if top_pick.success && !front_pick.success {
                found = Some((seed, parcel.id, top_pick, front_pick));
                break 'seeds;
            }
        }
    }
    let (seed, id, top, front) = found.expect("a carton only the top approach takes");
    eprintln!(
        "seed {seed}, carton {id}: top pick placed, front pick failed ({:?})",
        front.failure
    );
    assert!(top.success && top.reward > 0.0);
}

#[test]
fn a_pick_along_the_normal_of_a_front_face_takes_the_top_right_cube() {
    let approaches = [Approach::Normal];
    let mut env = env_with(SceneFamily::PAPER, &approaches);
    let observation = env.reset(0);
    let mut scripted = unload_sim::policy::ScriptedPolicy::for_episode(&env.config().episode);
    let action = unload_sim::Policy::act(&mut scripted, &observation);
    assert_eq!(action.channel, 0);
    let info = env.step(action).unwrap().info;
    assert_eq!(info.approach, Approach::Normal);
    assert!(info.success, "{:?}", info.failure);
}

#[test]
fn a_channel_or_an_approach_list_the_episode_does_not_have_is_a_clear_error() {
    let mut env = env_with(SceneFamily::PAPER, &[Approach::Front, Approach::Top]);
    env.reset(0);
    let error = env.step(Action::at(2, 100)).unwrap_err().to_string();
    assert!(
        error.contains("channel 2") && error.contains("2 approaches"),
        "{error}"
    );

    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../assets/episode.toml"
    ))
    .unwrap();
    let with =
        |list: &str| text.replace("approaches = [\"front\"]", &format!("approaches = {list}"));
    assert!(text.contains("approaches = [\"front\"]"));
    let empty = EpisodeConfig::from_toml_str(&with("[]")).unwrap_err();
    assert!(
        format!("{empty:#}").contains("approaches is empty"),
        "{empty:#}"
    );
    let unknown = EpisodeConfig::from_toml_str(&with("[\"side\"]")).unwrap_err();
    let unknown = format!("{unknown:#}");
    assert!(
        unknown.contains("approaches") && unknown.contains("side") && unknown.contains("front"),
        "{unknown}"
    );
    let twice = EpisodeConfig::from_toml_str(&with("[\"top\", \"top\"]")).unwrap_err();
    assert!(format!("{twice:#}").contains("twice"), "{twice:#}");
}

/// Pixels of `frame` that are mostly green and mostly red.
fn green_and_red(frame: &unload_sim::camera::Frame) -> (usize, usize) {
    let (mut green, mut red) = (0, 0);
    for c in frame.rgb.chunks(3) {
        let [r, g, b] = [c[0], c[1], c[2]].map(i32::from);
        green += usize::from(g > r + 80 && g > b + 80);
        red += usize::from(r > g + 80 && r > b + 80);
    }
    (green, red)
}

#[test]
fn a_pick_picture_fills_the_sealed_cups_green_and_the_others_red() {
    let mut env = env_with(SceneFamily::MIXED, &[Approach::Front]);
    let observation = env.reset(held_out(SceneFamily::MIXED, 0));
    let mut scripted = unload_sim::policy::ScriptedPolicy::for_episode(&env.config().episode);
    let action = unload_sim::Policy::act(&mut scripted, &observation);
    let info = env.step(action).unwrap().info;
    let (approach, contact) = env
        .last_contact()
        .expect("the scripted pick touched a carton");
    assert_eq!(approach, Approach::Front);
    assert_eq!(info.success, !contact.sealed.is_empty(), "{info:?}");
    let pad = env.scene().unwrap().grip().pad().clone();
    assert!(pad.cups.len() > 1);
    // On a plain grey frame every green or red pixel is the drawing's.
    let full = env.render_full().unwrap();
    let grey = unload_sim::camera::Frame {
        rgb: vec![128; full.rgb.len()],
        ..full
    };
    let draw = |sealed: &[[f32; 2]]| {
        let contact = unload_sim::planner::Contact {
            tool: contact.tool,
            sealed: sealed.to_vec(),
        };
        unload_sim::pick_picture::pick_picture(grey.clone(), env.camera(), &pad, &contact)
    };
    let (green, red) = green_and_red(&draw(&[]));
    assert!(
        green == 0 && red > 100,
        "no cup sealed: {green} green, {red} red pixels"
    );
    let (green, red) = green_and_red(&draw(&pad.cups));
    assert!(
        green > 100 && red == 0,
        "all sealed: {green} green, {red} red pixels"
    );
    let half = &pad.cups[..pad.cups.len() / 2];
    let (green, red) = green_and_red(&draw(half));
    let share = green as f32 / (green + red) as f32;
    assert!(
        (0.3..0.7).contains(&share),
        "half sealed: {green} green, {red} red pixels"
    );
}
