//! The thread behind each simulator of a vector: it owns the simulator, takes commands
//! (reset, step) one at a time and hands back what each gave.

use crate::aim::Reach;
use crossbeam_channel::{Receiver, Sender};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::panic::AssertUnwindSafe;
use unload_sim::{Action, EpisodeSummary, Observation, StepInfo, UnloadEnv, seeds};

/// Resets a simulator draws in a row at most, looking for a scene with a decision to take.
const RESET_TRIES: usize = 100;

/// What a worker is asked to do.
#[derive(Debug, Clone, Copy)]
pub enum Command {
    /// Start the episode of this seed.
    Reset(u64),
    /// Take this decision, or reset if the last one ended the episode (next-step autoreset).
    Step(Action),
}

/// What one command gave.
pub struct Done {
    /// The simulator's index in the vector.
    pub id: usize,
    /// The outcome, or what went wrong (a simulator error or a panic's message).
    pub outcome: Result<Outcome, String>,
}

/// A command's result.
pub struct Outcome {
    /// The step's reward (0 for a reset).
    pub reward: f32,
    /// Whether the episode ended.
    pub done: bool,
    /// The step's details; None for a reset (an autoreset included).
    pub step: Option<StepInfo>,
    /// The observation the next decision is taken in.
    pub observation: Observation,
    /// Its depth plane (empty unless asked for).
    pub depth: Vec<f32>,
    /// The episode so far.
    pub summary: EpisodeSummary,
}

/// One simulator and its stream of autoreset seeds.
struct Slot {
    env: UnloadEnv,
    reach: Reach,
    /// The observation the next decision is taken in, kept with the reach check on (the
    /// aim reads it).
    observation: Option<Observation>,
    /// Seeds of the episodes after the first (training seeds), seeded by the reset seed.
    seeds: ChaCha8Rng,
    /// Whether the last step ended the episode: the next step resets instead.
    ended: bool,
    depth: bool,
}

/// Starts the episode of `seed` in `env`. A scene that settles with nothing to pick (no
/// decision to take) is passed over for the next training seed of `stream`; the single
/// env and the vector both start episodes so.
pub fn start_episode(env: &mut UnloadEnv, seed: u64, stream: &mut ChaCha8Rng) -> Observation {
    let mut observation = env.reset(seed);
    for _ in 1..RESET_TRIES {
        if !env.is_done() {
            break;
        }
        observation = env.reset(seeds::training(stream.random()));
    }
    observation
}

impl Slot {
    fn reset(&mut self, seed: u64) -> Observation {
        self.ended = false;
        start_episode(&mut self.env, seed, &mut self.seeds)
    }

    fn run(&mut self, command: Command) -> anyhow::Result<Outcome> {
        let (reward, done, step, observation) = match command {
            Command::Reset(seed) => {
                self.seeds = ChaCha8Rng::seed_from_u64(seed);
                (0.0, false, None, self.reset(seed))
            }
            Command::Step(_) if self.ended => {
                let seed = seeds::training(self.seeds.random());
                (0.0, false, None, self.reset(seed))
            }
            Command::Step(action) => {
                let taken = match &self.observation {
                    Some(observation) => self.reach.taken(observation, action),
                    None => action,
                };
                let result = self.env.step(taken)?;
                self.ended = result.done;
                (
                    result.reward,
                    result.done,
                    Some(result.info),
                    result.observation,
                )
            }
        };
        if self.reach.is_on() {
            self.observation = Some(observation.clone());
        }
        let depth = match (self.depth, self.env.frame()) {
            (true, Some(frame)) => frame.depth.clone(),
            _ => Vec::new(),
        };
        Ok(Outcome {
            reward,
            done,
            step,
            observation,
            depth,
            summary: self.env.summary().clone(),
        })
    }
}

/// Runs simulator `id` (`env`) until its command channel closes. A panic is caught and
/// reported as that command's error, so the vector never waits for an answer that
/// cannot come.
pub fn run(
    id: usize,
    env: UnloadEnv,
    depth: bool,
    commands: Receiver<Command>,
    results: Sender<Done>,
) {
    let mut slot = Slot {
        reach: Reach::of(&env),
        observation: None,
        env,
        seeds: ChaCha8Rng::seed_from_u64(0),
        ended: false,
        depth,
    };
    while let Ok(command) = commands.recv() {
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| slot.run(command)))
            .map_err(|panic| {
                let message = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                format!("the simulator panicked: {message}")
            })
            .and_then(|r| r.map_err(|e| format!("{e:#}")));
        if results.send(Done { id, outcome }).is_err() {
            return;
        }
    }
}
