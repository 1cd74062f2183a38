//! A scene family and a policy added from outside the crate through the registration
//! points alone (`SceneFamily::register`, `PolicyKind::register`), with nothing else
//! edited: a test-only family (a tower of three cubes) and a test-only policy (the
//! highest pixel of a parcel inside W_I). The environment plays them, configs and the
//! command line's parser find them by name, the family's held-out seeds come from its
//! own id, and `blend` draws it. Its own test binary: a registration is global.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unload_sim::camera::Look;
use unload_sim::config::SceneConfig;
use unload_sim::physics::{ParcelSpawn, SceneLayout};
use unload_sim::registry::families::{FamilyDef, Generator};
use unload_sim::registry::policies::PolicyDef;
use unload_sim::rollout::run_episode;
use unload_sim::seeds::held_out;
use unload_sim::{Action, EnvConfig, Observation, Policy, PolicyKind, SceneFamily, UnloadEnv};

/// Three of the paper's cubes stacked where the paper wall's middle column stands.
fn tower(scene: &SceneConfig, _rng: &mut ChaCha8Rng) -> Vec<ParcelSpawn> {
    let (w, p) = (&scene.wall, &scene.parcel);
    let [x, y, z] = w.first_center;
    let y = y - w.column_pitch * (w.columns / 2) as f32;
    (0..3)
        .map(|k| ParcelSpawn {
            id: k,
            center: [x, y, z + w.row_pitch * k as f32],
            rotation: [0.0, 0.0, 0.0, 1.0],
            half_extents: [p.edge / 2.0; 3],
            mass: p.mass,
            look: Look::plain([0.6, 0.4, 0.2]),
        })
        .collect()
}

static TOWER: FamilyDef = FamilyDef {
    name: "test-tower",
    seed_id: 9,
    about: "three cubes in a column",
    paper_cup: true,
    blends: true,
    generator: Generator::Parcels(tower),
};

/// The highest (first in raster order) pixel of a parcel inside W_I.
struct HighestParcelPixel;

impl Policy for HighestParcelPixel {
    fn act(&mut self, observation: &Observation) -> Action {
        let pixel = (0..observation.segmentation.len())
            .find(|&i| observation.segmentation[i] >= 0 && observation.workspace_mask[i])
            .unwrap_or(0);
        Action::from_index(pixel)
    }
}

static HIGHEST: PolicyDef = PolicyDef {
    name: "test-highest-pixel",
    about: "the highest parcel pixel inside W_I",
    label: "highest pixel (test)",
    needs_simulator: false,
    build: |_, _| Box::new(HighestParcelPixel),
};

#[test]
fn a_family_and_a_policy_registered_from_outside_are_played_found_and_blended() {
    let family = SceneFamily::register(&TOWER).unwrap();
    let kind = PolicyKind::register(&HIGHEST).unwrap();
    assert_eq!("test-tower".parse::<SceneFamily>().unwrap(), family);
    assert_eq!("test-highest-pixel".parse::<PolicyKind>().unwrap(), kind);
    assert!(SceneFamily::names().ends_with("test-tower"));

    // The environment plays the family with the policy, from a config that names it.
    let config: EnvConfig = EnvConfig::default().with_scene("test-tower".parse().unwrap());
    let mut env = UnloadEnv::new(config.clone()).unwrap();
    let mut policy = kind.build(0, &config.episode);
    let summary = run_episode(
        &mut env,
        policy.as_mut(),
        held_out(family, 0),
        |_, _| Ok(()),
    )
    .unwrap();
    assert_eq!(summary.parcels, 3, "{summary:?}");
    assert!(summary.picks >= 1, "{summary:?}");

    // Its held-out seeds are its own id's range, beside the built-ins'.
    let paper = held_out(SceneFamily::PAPER, 5);
    assert_eq!(held_out(family, 5) - paper, 9 << 56);

    // `blend` draws it.
    let blend = EnvConfig::default().with_scene(SceneFamily::BLEND).scene;
    let drawn = (0..200).any(|seed| {
        SceneLayout::generate(&blend, &mut ChaCha8Rng::seed_from_u64(seed)).family == family
    });
    assert!(drawn, "blend never drew the registered family");

    // A name or a seed id already taken is refused.
    static CLASH: FamilyDef = FamilyDef {
        name: "test-clash",
        seed_id: 1,
        about: "takes mixed's seed id",
        paper_cup: true,
        blends: false,
        generator: Generator::Parcels(tower),
    };
    let error = SceneFamily::register(&CLASH).unwrap_err().to_string();
    assert!(error.contains("seed id 1 is \"mixed\"'s"), "{error}");
    static OUT_OF_RANGE: FamilyDef = FamilyDef {
        name: "test-out-of-range",
        seed_id: 128,
        about: "its held-out seeds would be paper's",
        paper_cup: true,
        blends: false,
        generator: Generator::Parcels(tower),
    };
    let error = SceneFamily::register(&OUT_OF_RANGE)
        .unwrap_err()
        .to_string();
    assert!(error.contains("not below 128"), "{error}");
    let error = PolicyKind::register(&HIGHEST).unwrap_err().to_string();
    assert!(error.contains("registered already"), "{error}");
}
