//! Episode rules and the environment API: scripted success, out-of-workspace picks, the
//! horizon, errors, determinism.

mod common;

use unload_sim::config::ColumnOrder;
use unload_sim::policy::{Policy, RandomPolicy, SafeRandomPolicy, ScriptedPolicy};
use unload_sim::rollout::run_episode;
use unload_sim::{Action, EnvConfig, RewardKind, UnloadEnv};

#[test]
fn scripted_policy_picks_42_of_42_on_ten_seeds_in_either_column_order() {
    for first in [ColumnOrder::Right, ColumnOrder::Left] {
        let mut config = EnvConfig::default();
        config.episode.scripted.first = first;
        let mut env = UnloadEnv::new(config.clone()).unwrap();
        for seed in 0..10 {
            let mut policy = ScriptedPolicy::new(config.episode.scripted.clone());
            let summary = run_episode(&mut env, &mut policy, seed, |_, _| Ok(())).unwrap();
            assert_eq!(
                summary.picks, 42,
                "{first:?} first, seed {seed}: {summary:?}"
            );
            assert_eq!(summary.out_of_workspace, 0, "seed {seed}: {summary:?}");
        }
    }
}

#[test]
fn an_action_outside_the_workspace_removes_the_top_parcel_and_costs_one_step() {
    let mut env = common::env();
    let observation = env.reset(11);
    let before: Vec<_> = {
        let scene = env.scene().unwrap();
        scene
            .parcels()
            .iter()
            .map(|p| (p.id, scene.pose(p).translation))
            .collect()
    };
    let result = env.step(common::floor_pixel(&observation)).unwrap();
    let info = &result.info;
    assert!(!info.in_workspace && !info.success);
    assert_eq!((info.removed, info.remaining, info.reward), (1, 41, 0.0));
    assert_eq!(env.t(), 1);
    assert_eq!(env.summary().out_of_workspace, 1);
    let scene = env.scene().unwrap();
    assert!(
        scene.center(41).is_none(),
        "the top-right parcel (k = 6, j = 5) goes first"
    );
    for (id, c) in before.iter().filter(|(id, _)| *id != 41) {
        assert_eq!(
            scene.center(*id),
            Some(*c),
            "parcel {id} moved without any motion"
        );
    }
}

#[test]
fn an_episode_ends_after_at_most_42_decisions_and_then_refuses_steps() {
    let mut env = common::env();
    let mut policy = RandomPolicy::new(4);
    let mut decisions = 0;
    let summary = run_episode(&mut env, &mut policy, 4, |_, result| {
        let Some(result) = result else { return Ok(()) };
        decisions += 1;
        assert!(result.info.removed >= 1);
        Ok(())
    })
    .unwrap();
    assert!(decisions <= 42 && decisions == summary.steps);
    assert!(env.is_done());
    assert_eq!(env.t(), 42);
    let error = env.step(Action::at(0, 65)).unwrap_err();
    assert!(error.to_string().contains("ended"), "{error}");
}

#[test]
fn every_failed_pick_in_w_i_is_counted_under_its_reason() {
    const CLASSES: [&str; 4] = [
        "unreachable",
        "timed out",
        "touched nothing",
        "lost from the cup",
    ];
    let mut env = common::env();
    let mut policy = SafeRandomPolicy::new(5);
    let mut failed = [0usize; 4];
    let summary = run_episode(&mut env, &mut policy, 5, |_, result| {
        if let Some(info) = result.map(|r| &r.info)
            && info.in_workspace
            && !info.success
        {
            let why = info.failure.as_deref().expect("a failed pick says why");
            let class = CLASSES.iter().position(|c| why.contains(c));
            failed[class.unwrap_or_else(|| panic!("unknown failure {why}"))] += 1;
        }
        Ok(())
    })
    .unwrap();
    let counted: usize = summary.failures.values().sum();
    assert_eq!(
        counted,
        summary.steps - summary.picks - summary.out_of_workspace
    );
    assert!(
        counted > 0,
        "a random-in-W_I episode fails some picks: {summary:?}"
    );
    for (class, n) in CLASSES.iter().zip(failed) {
        let tallied: usize = (summary.failures.iter())
            .filter(|(kind, _)| kind.contains(class))
            .map(|(_, n)| n)
            .sum();
        assert_eq!(tallied, n, "{class}: {:?}", summary.failures);
    }
}

#[test]
fn bad_steps_are_errors_not_panics() {
    let mut env = common::env();
    assert!(env.step(Action::at(0, 65)).is_err(), "step before reset");
    env.reset(0);
    let error = env
        .step(Action {
            channel: 0,
            u: 64,
            v: 0,
        })
        .unwrap_err();
    assert!(error.to_string().contains("outside"), "{error}");
    assert!(env.step(Action::from_index(4096)).is_err());
}

#[test]
fn same_seed_and_actions_give_identical_results() {
    let run = || {
        let mut env = common::env();
        let mut policy = SafeRandomPolicy::new(9);
        let mut observation = env.reset(21);
        let mut trace = vec![observation.clone()];
        let mut infos = Vec::new();
        for _ in 0..6 {
            let result = env.step(policy.act(&observation)).unwrap();
            infos.push(format!("{:?} {}", result.info, result.reward.to_bits()));
            observation = result.observation;
            trace.push(observation.clone());
            if result.done {
                break;
            }
        }
        (trace, infos, env.summary().clone())
    };
    let (a, b) = (run(), run());
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
    for (x, y) in a.0.iter().zip(&b.0) {
        assert_eq!(x.rgb, y.rgb);
        assert_eq!(x.segmentation, y.segmentation);
        let bits =
            |o: &unload_sim::Observation| o.xyz.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(x), bits(y));
    }
}

#[test]
fn observation_mask_matches_the_workspace_and_rewards_follow_the_kind() {
    let mut env = common::env();
    let observation = env.reset(2);
    assert_eq!(observation.rgb.len(), 64 * 64 * 3);
    assert_eq!(observation.xyz.len(), 64 * 64 * 3);
    assert_eq!(observation.workspace_mask.len(), 64 * 64);
    let floor = common::floor_pixel(&observation);
    assert!(
        !observation.workspace_mask[floor.index()],
        "floor pixels are outside W_I"
    );
    assert!(observation.workspace_mask.iter().filter(|&&m| m).count() > 500);
    let frame = observation.frame().unwrap();
    let pixel = |f: usize| &frame[4 * f..4 * f + 4];
    let wall = (0..64 * 64)
        .find(|&f| observation.workspace_mask[f])
        .unwrap();
    let z = observation.xyz[3 * wall + 2];
    assert_eq!(pixel(wall)[..3], observation.rgb[3 * wall..3 * wall + 3]);
    assert_eq!(
        pixel(wall)[3],
        (z / unload_sim::env::HEIGHT_STEP_M).round() as u8
    );
    assert!(pixel(wall)[3] > 20, "a wall pixel above the floor");
    assert!(pixel(floor.index())[3] <= 1, "the floor is at height 0");

    let binary = EnvConfig::default().with_reward(RewardKind::Binary);
    assert_eq!(binary.episode.reward(true, 1.5, 1.2), 1.0);
    let vertical = EnvConfig::default();
    assert_eq!(vertical.episode.reward(true, 1.5, 1.2), 1.0 + 2.0 * 1.5);
    assert_eq!(vertical.episode.reward(false, 1.5, 1.2), 0.0);
    let centre = EnvConfig::default().with_reward(RewardKind::ParcelCentre);
    assert_eq!(centre.episode.reward(true, 1.5, 1.2), 1.0 + 2.0 * 1.2);
    assert_eq!(centre.episode.reward(false, 1.5, 1.2), 0.0);
}

#[test]
fn the_parcel_centre_reward_counts_the_picked_parcels_height_not_the_aims() {
    use unload_sim::SceneFamily;
    use unload_sim::seeds::held_out;
    let config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_reward(RewardKind::ParcelCentre);
    let mut policy = ScriptedPolicy::new(config.episode.scripted.clone());
    let mut env = UnloadEnv::new(config).unwrap();
    let mut observation = env.reset(held_out(SceneFamily::MIXED, 1));
    let mut checked = 0;
    while !env.is_done() && checked < 3 {
        let scene = env.scene().unwrap();
        let centres: Vec<(u32, f32)> = scene
            .parcels()
            .iter()
            .map(|p| (p.id, scene.center(p.id).unwrap().z))
            .collect();
        let step = env.step(policy.act(&observation)).unwrap();
        observation = step.observation;
        let info = step.info;
        if !info.success {
            assert_eq!(info.reward, 0.0);
            continue;
        }
        let scene = env.scene().unwrap();
        let gone: Vec<f32> = centres
            .iter()
            .filter(|(id, _)| scene.center(*id).is_none())
            .map(|&(_, z)| z)
            .collect();
        let &[z] = gone.as_slice() else {
            continue; // another parcel left with the picked one: which is which is unknown
        };
        assert!(
            (info.reward - (1.0 + 2.0 * z)).abs() < 1e-5,
            "{} vs centre {z}",
            info.reward
        );
        assert!(
            (z - info.pick_point[2]).abs() > 1e-3,
            "aim and centre at one height"
        );
        checked += 1;
    }
    assert_eq!(checked, 3, "three successful picks checked");
}
