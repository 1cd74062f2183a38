//! The arm and the scene: with the floor rule on, no link goes below the floor in any
//! pick; floor crossings, the links' contacts with parcels and grasps of a parcel other
//! than the one under p(a) are reported.

use unload_sim::policy::{Policy, SafeRandomPolicy, ScriptedPolicy};
use unload_sim::{EnvConfig, EpisodeSummary, UnloadEnv};

/// Five scripted and five random-in-W_I episodes with the floor rule `reject`: their
/// summaries (scripted, random) and the deepest floor crossing any step reported.
fn episodes(reject: bool) -> (Vec<EpisodeSummary>, Vec<EpisodeSummary>, f32) {
    let mut config = EnvConfig::default();
    config.robot.ik.reject_below_floor = reject;
    let mut env = UnloadEnv::new(config.clone()).unwrap();
    let (mut scripted, mut random, mut deepest) = (Vec::new(), Vec::new(), 0.0f32);
    for seed in 0..5 {
        let policies: [Box<dyn Policy>; 2] = [
            Box::new(ScriptedPolicy::new(config.episode.scripted.clone())),
            Box::new(SafeRandomPolicy::new(seed)),
        ];
        for (i, mut policy) in policies.into_iter().enumerate() {
            let mut observation = env.reset(seed);
            let mut episode = 0.0f32;
            while !env.is_done() {
                let result = env.step(policy.act(&observation)).unwrap();
                episode = episode.max(result.info.arm_below_floor);
                observation = result.observation;
            }
            let summary = env.summary().clone();
            assert_eq!(summary.arm_below_floor, episode, "seed {seed}");
            deepest = deepest.max(episode);
            [&mut scripted, &mut random][i].push(summary);
        }
    }
    (scripted, random, deepest)
}

#[test]
fn with_the_floor_rule_on_by_default_no_link_goes_below_the_floor() {
    assert!(EnvConfig::default().robot.ik.reject_below_floor);
    let (scripted, _, deepest) = episodes(true);
    for s in &scripted {
        assert_eq!(s.picks, 42, "{s:?}");
    }
    assert_eq!(
        deepest, 0.0,
        "a link reached {deepest:.3} m below the floor"
    );
}

#[test]
fn the_report_shows_floor_crossings_link_contacts_and_other_grasps() {
    let (scripted, random, deepest) = episodes(false);
    assert!(
        deepest > 0.05,
        "deepest {deepest:.3} m: no floor crossing seen"
    );
    for s in &scripted {
        assert_eq!((s.arm_contacts, s.grasped_other), (0, 0), "{s:?}");
    }
    let contacts: usize = random.iter().map(|s| s.arm_contacts).sum();
    let other: usize = random.iter().map(|s| s.grasped_other).sum();
    assert!(contacts > 0 && other > 0, "{random:?}");
}
