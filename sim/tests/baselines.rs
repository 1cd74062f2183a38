//! The observation-only heuristic: it reads no ground truth, aims at the highest front
//! face, and clears most of the paper's wall.

use unload_sim::policy::{HeuristicPolicy, Policy};
use unload_sim::rollout::run_episode;
use unload_sim::{EnvConfig, SceneFamily, UnloadEnv};

#[test]
fn the_heuristic_ignores_the_segmentation_and_aims_at_the_top_row() {
    let mut env = UnloadEnv::new(EnvConfig::default()).unwrap();
    let observation = env.reset(0);
    let action = HeuristicPolicy::default().act(&observation);
    let mut blind = observation.clone();
    blind.segmentation.fill(-2);
    assert_eq!(HeuristicPolicy::default().act(&blind), action);
    // Ids 36..41 are the top row of the paper's wall.
    let seen = observation.segmentation[action.index()];
    assert!(
        (36..42).contains(&seen),
        "aimed at parcel {seen} ({action:?})"
    );
}

#[test]
fn the_heuristic_clears_most_of_the_paper_wall_and_picks_on_mixed_walls() {
    for (family, least) in [(SceneFamily::PAPER, 0.6), (SceneFamily::MIXED, 0.3)] {
        let mut env = UnloadEnv::new(EnvConfig::default().with_scene(family)).unwrap();
        for seed in 0..2 {
            let summary = run_episode(&mut env, &mut HeuristicPolicy::default(), seed, |_, _| {
                Ok(())
            })
            .unwrap();
            assert!(
                summary.pick_rate >= least,
                "{family:?} seed {seed}: {summary:?}"
            );
        }
    }
}

#[test]
fn the_oracle_searches_copies_of_the_scene_deterministically_and_picks_where_scripted_fails() {
    use unload_sim::policy::{ScriptedPolicy, SearchOracle};
    // Held-out mixed seed 0: the oracle's first decisions all pick, twice the same way.
    let family = SceneFamily::MIXED;
    let config = EnvConfig::default().with_scene(family);
    let seed = unload_sim::seeds::held_out(family, 0);
    let mut env = UnloadEnv::new(config.clone()).unwrap();
    let play = |env: &mut UnloadEnv, decisions: usize| {
        let mut oracle = SearchOracle::new(config.episode.scripted.clone());
        let mut observation = env.reset(seed);
        let mut actions = Vec::new();
        for _ in 0..decisions {
            let action = oracle.act_in(env, &observation);
            let result = env.step(action).unwrap();
            assert!(result.info.success, "{action:?}: {:?}", result.info);
            actions.push(action);
            observation = result.observation;
        }
        (actions, oracle.cost())
    };
    let (actions, cost) = play(&mut env, 4);
    assert_eq!(play(&mut env, 4).0, actions);
    assert_eq!(cost.decisions, 4);
    assert!(cost.tried >= 4 * 10, "{cost:?}");
    // Where the scripted policy's first pick fails, the oracle's succeeds.
    let mut scripted = ScriptedPolicy::new(config.episode.scripted.clone());
    let fails = (0..40)
        .map(|i| unload_sim::seeds::held_out(SceneFamily::MESSY, i))
        .find(|&seed| {
            let mut env =
                UnloadEnv::new(EnvConfig::default().with_scene(SceneFamily::MESSY)).unwrap();
            let observation = env.reset(seed);
            let failed = !env.step(scripted.act(&observation)).unwrap().info.success;
            let mut oracle = SearchOracle::new(config.episode.scripted.clone());
            let observation = env.reset(seed);
            failed
                && env
                    .step(oracle.act_in(&env, &observation))
                    .unwrap()
                    .info
                    .success
        });
    assert!(
        fails.is_some(),
        "no messy heap where only the oracle's first pick succeeds"
    );
}

#[test]
fn a_copy_of_the_simulator_steps_exactly_as_the_original() {
    use unload_sim::policy::ScriptedPolicy;
    let family = SceneFamily::MIXED;
    let config = EnvConfig::default().with_scene(family);
    let mut env = UnloadEnv::new(config.clone()).unwrap();
    let mut observation = env.reset(unload_sim::seeds::held_out(family, 3));
    let mut policy = ScriptedPolicy::new(config.episode.scripted.clone());
    let boxes = |env: &UnloadEnv| format!("{:?}", env.scene().unwrap().scene_boxes());
    for _ in 0..4 {
        let action = policy.act(&observation);
        let mut copy = env.clone();
        let tried = copy.step(action).unwrap();
        let result = env.step(action).unwrap();
        assert!(result.info.success, "{:?}", result.info);
        assert_eq!(format!("{:?}", tried.info), format!("{:?}", result.info));
        assert!(
            boxes(&copy) == boxes(&env),
            "{action:?}: the copy's scene differs"
        );
        if result.done {
            break;
        }
        observation = result.observation;
    }
}
