//! The heuristic warm-up: the random phase's picks are the heuristic's where its share
//! says so, and uniform otherwise.

use std::sync::{Arc, Mutex};

use unload_actors::actor::{Actor, ActorProgress, ActorSettings, episode_seed};
use unload_actors::policy::ActorPolicy;
use unload_actors::weights_broadcast::WeightsBroadcast;
use unload_networks::{Architecture, LearnerConfig, PolicyWeights};
use unload_replay::{Transition, TransitionSink};
use unload_sim::policy::HeuristicPolicy;
use unload_sim::{Action, EnvConfig, Observation, Policy, UnloadEnv};

/// Keeps the actions of every transition it is sent.
struct Collected(Arc<Mutex<Vec<u16>>>);

impl TransitionSink for Collected {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        let mut actions = self.0.lock().unwrap();
        actions.extend(transitions.iter().map(|t| t.action));
        Ok(())
    }
}

/// The heuristic, noting every pick it makes.
struct Noted(HeuristicPolicy, Vec<u16>);

impl Policy for Noted {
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
        UnloadEnv::new(EnvConfig::default()).unwrap(),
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
    let mut heuristic = Noted(HeuristicPolicy::default(), Vec::new());
    let seed = episode_seed(SEED, 0, 0);
    unload_sim::rollout::run_episode(&mut env, &mut heuristic, seed, |_, _| Ok(())).unwrap();
    let expected = heuristic.1;
    assert!(expected.len() > 10, "{expected:?}");
    assert_eq!(first_episode_actions(1.0), expected);
    let (uniform, half) = (first_episode_actions(0.0), first_episode_actions(0.5));
    assert_ne!(uniform, expected);
    assert_ne!(half, expected, "half the steps are uniform");
    assert_ne!(half, uniform, "half the steps are the heuristic's");
}
