//! The warm-up: the random phase's picks are the heuristic's where its share says so,
//! and uniform in the episode's pick mask otherwise.

use std::sync::{Arc, Mutex};

use unload_actors::actor::{Actor, ActorProgress, ActorSettings, episode_seed};
use unload_actors::policy::ActorPolicy;
use unload_actors::weights_broadcast::WeightsBroadcast;
use unload_networks::{Architecture, LearnerConfig, PolicyWeights};
use unload_replay::{Transition, TransitionSink, WorkspaceMask};
use unload_sim::policy::HeuristicPolicy;
use unload_sim::{Action, EnvConfig, Observation, PickAim, Policy, PolicyKind, UnloadEnv};

/// Keeps the action and the next state's mask of every transition it is sent.
struct Collected(Arc<Mutex<Vec<(u16, WorkspaceMask)>>>);

impl TransitionSink for Collected {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        let mut kept = self.0.lock().unwrap();
        kept.extend(transitions.iter().map(|t| (t.action, t.next_mask)));
        Ok(())
    }
}

/// A policy, noting every pick it makes.
struct Noted<P>(P, Vec<u16>);

impl<P: std::ops::DerefMut<Target: Policy>> Policy for Noted<P> {
    fn act(&mut self, observation: &Observation) -> Action {
        let action = self.0.act(observation);
        self.1.push(action.flat() as u16);
        action
    }
}

const SEED: u64 = 7;

/// The stored actions of actor 0's first episode on the paper's wall, all of it in the
/// random phase, with `share` of its steps the heuristic's.
fn first_episode_actions(share: f64) -> Vec<u16> {
    first_episode_actions_in(EnvConfig::default(), share)
}

/// The same in episodes of `env`.
fn first_episode_actions_in(env: EnvConfig, share: f64) -> Vec<u16> {
    first_episode_in(env, share)
        .into_iter()
        .map(|t| t.0)
        .collect()
}

/// The stored (action, next mask) of that episode.
fn first_episode_in(env: EnvConfig, share: f64) -> Vec<(u16, WorkspaceMask)> {
    let config: LearnerConfig =
        toml::from_str(include_str!("../../networks/tests/small_learner.toml")).unwrap();
    let arch = Architecture::new(config.network);
    let weights =
        PolicyWeights::from_tensors(0, config.network, &arch.init_params(config.seed)).unwrap();
    let settings = ActorSettings {
        id: 0,
        seed: SEED,
        random_steps: 1_000,
        heuristic_warmup: share,
        mask: true,
        send_batch: 1,
        resume: ActorProgress::default(),
        n_step: 1,
        gamma: config.gamma,
    };
    let actions = Arc::new(Mutex::new(Vec::new()));
    let mut actor = Actor::new(
        settings,
        UnloadEnv::new(env).unwrap(),
        ActorPolicy::new(&config, &weights).unwrap(),
        Collected(actions.clone()),
        WeightsBroadcast::default(),
    );
    actor.run_episode().unwrap();
    actions.lock().unwrap().clone()
}

#[test]
fn the_warm_up_takes_the_heuristics_picks_in_its_share_of_the_random_phase() {
    let mut env = UnloadEnv::new(EnvConfig::default()).unwrap();
    let mut heuristic = Noted(Box::new(HeuristicPolicy::default()), Vec::new());
    let seed = episode_seed(SEED, 0, 0);
    unload_sim::rollout::run_episode(&mut env, &mut heuristic, seed, |_, _| Ok(())).unwrap();
    let expected = heuristic.1;
    assert!(expected.len() > 10, "{expected:?}");
    assert_eq!(first_episode_actions(1.0), expected);
    let (uniform, half) = (first_episode_actions(0.0), first_episode_actions(0.5));
    // Share 0 is the paper's phase: the uniform policy of the actor's seed, as before.
    let mut env = UnloadEnv::new(EnvConfig::default()).unwrap();
    let mut random = Noted(
        PolicyKind::RANDOM_SAFE.build(SEED, &env.config().episode),
        Vec::new(),
    );
    unload_sim::rollout::run_episode(&mut env, &mut random, seed, |_, _| Ok(())).unwrap();
    assert_eq!(uniform, random.1);
    assert_ne!(uniform, expected);
    assert_ne!(half, expected, "half the steps are uniform");
    assert_ne!(half, uniform, "half the steps are the heuristic's");
}

/// The heuristic's candidates in each state of its own episode, and the pick it took.
struct Ranked(HeuristicPolicy, Vec<(Vec<u16>, u16)>);

impl Policy for Ranked {
    fn act(&mut self, observation: &Observation) -> Action {
        self.0.act(observation)
    }

    fn act_in(&mut self, env: &UnloadEnv, observation: &Observation) -> Action {
        let ranked = self.0.ranked(observation);
        let taken = self.0.act_in(env, observation);
        let flat = |a: Action| a.flat() as u16;
        self.1
            .push((ranked.into_iter().map(flat).collect(), flat(taken)));
        taken
    }
}

#[test]
fn with_an_aim_the_warm_up_stores_the_heuristics_candidate_and_takes_its_aim() {
    let env = EnvConfig::default()
        .with_scene(unload_sim::SceneFamily::MIXED)
        .with_approaches(vec![unload_sim::Approach::Front, unload_sim::Approach::Top])
        .with_reach_check(true)
        .with_aim(PickAim::Seal);
    let mut sim = UnloadEnv::new(env.clone()).unwrap();
    let mut heuristic = Ranked(HeuristicPolicy::new(&env.episode.approaches), Vec::new());
    let seed = episode_seed(SEED, 0, 0);
    unload_sim::rollout::run_episode(&mut sim, &mut heuristic, seed, |_, _| Ok(())).unwrap();
    let stored = first_episode_actions_in(env, 1.0);
    assert_eq!(stored.len(), heuristic.1.len());
    let mut aimed = 0;
    for (action, (ranked, taken)) in stored.iter().zip(&heuristic.1) {
        assert!(
            ranked.contains(action),
            "{action} is none of the candidates {ranked:?}"
        );
        aimed += usize::from(action != taken);
    }
    assert!(
        aimed > 0,
        "no pick was aimed away from its candidate: the test shows nothing"
    );
}

#[test]
fn the_uniform_warm_up_draws_among_face_centres_where_the_episode_masks_to_them() {
    let env = EnvConfig::default().with_scene(unload_sim::SceneFamily::MIXED);
    let mut sim = UnloadEnv::new(env.clone().with_mask_centres(true)).unwrap();
    let first = sim.reset(episode_seed(SEED, 0, 0));
    let mut mask = WorkspaceMask::from_bools(&sim.pick_mask(&first));
    let inside = first.workspace_mask.iter().filter(|&&m| m).count() as u32;
    assert!(mask.count() * 10 < inside, "{} of {inside}", mask.count());
    let stored = first_episode_in(env.with_mask_centres(true), 0.0);
    let steps = stored.len();
    assert!(steps > 5, "{steps}");
    for (step, (action, next)) in stored.into_iter().enumerate() {
        let pixel = Action::from_flat(usize::from(action)).index();
        // An empty mask (nothing in W_I) leaves every action.
        assert!(
            mask.count() == 0 || mask.contains(pixel),
            "step {step}: {action} outside the pick mask"
        );
        // The last state may show no face: its mask is then W_I's.
        let last = step + 1 == steps;
        assert!(
            last || next.count() * 10 < inside,
            "step {step}: next mask of {}",
            next.count()
        );
        mask = next;
    }
}
