//! An Ape-X actor: runs unloading episodes with the exploration policy and sends
//! every transition, with its initial priority, to the replay.

use std::time::Instant;

use crate::policy::ActorPolicy;
use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use unload_replay::{OBS_BYTES, Transition, TransitionSink, WorkspaceMask};
use unload_sim::env::{ReachCheck, Reached};
use unload_sim::policy::HeuristicPolicy;
use unload_sim::{Action, EpisodeSummary, Observation, Policy, PolicyKind, UnloadEnv};

use crate::metrics::ActorMetrics;
use crate::n_step::NStepWindow;
use crate::settings::AgentConfig;
use crate::weights_source::WeightsSource;

/// How an actor behaves; everything else comes from the policy and the simulator.
#[derive(Clone, Debug)]
pub struct ActorSettings {
    /// Actor id, recorded in every transition.
    pub id: u32,
    /// Seed of this actor's episodes and exploration; episode `e` is reset with a seed
    /// derived from (seed, id, e), so runs are reproducible.
    pub seed: u64,
    /// Uniformly random actions (in the pick mask when the mask is on) for this
    /// actor's first this many environment steps: its share of the paper's first 500
    /// ([`crate::settings::Schedule::random_steps_of`]).
    pub random_steps: u64,
    /// Share of those steps that take the heuristic's pick instead
    /// ([`crate::settings::Schedule::heuristic_warmup`]).
    pub heuristic_warmup: f64,
    /// Whether the uniform phase draws only in the pick mask (the safety mask on).
    pub mask: bool,
    /// Transitions sent per message to the replay.
    pub send_batch: usize,
    /// Where a restarted actor goes on: its episodes and steps so far.
    pub resume: ActorProgress,
    /// Steps per sent transition (`learner.n_step`) and the discount that folds them.
    pub n_step: usize,
    /// The learner's gamma.
    pub gamma: f32,
}

impl ActorSettings {
    /// The settings of actor `id` of a run of `config`, seeded with `seed`.
    pub fn of(config: AgentConfig<'_>, id: u32, seed: u64, resume: ActorProgress) -> Self {
        Self {
            id,
            seed,
            random_steps: config.schedule.random_steps_of(id),
            heuristic_warmup: config.schedule.heuristic_warmup,
            mask: config.learner.mask,
            send_batch: config.schedule.send_batch,
            resume,
            n_step: config.learner.n_step,
            gamma: config.learner.gamma,
        }
    }
}

/// How far one actor has got; a restarted actor continues from it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ActorProgress {
    /// Episodes finished (the next episode's number).
    pub episodes: u64,
    /// Environment steps taken.
    pub env_steps: u64,
}

/// One actor: its simulator, its copy of the target network and its replay sink.
pub struct Actor<S: TransitionSink, W: WeightsSource> {
    settings: ActorSettings,
    env: UnloadEnv,
    policy: ActorPolicy,
    sink: S,
    weights: W,
    rng: ChaCha8Rng,
    uniform: Box<dyn Policy>,
    heuristic: HeuristicPolicy,
    /// The episode's reach check, when its config has it on.
    reach: Option<ReachCheck>,
    progress: ActorProgress,
    window: NStepWindow,
    pending: Vec<Transition>,
    metrics: ActorMetrics,
}

impl<S: TransitionSink, W: WeightsSource> Actor<S, W> {
    /// Wires an actor.
    pub fn new(
        settings: ActorSettings,
        env: UnloadEnv,
        policy: ActorPolicy,
        sink: S,
        weights: W,
    ) -> Self {
        let seed = settings.seed ^ (u64::from(settings.id) << 32);
        let uniform = if settings.mask {
            PolicyKind::RANDOM_SAFE
        } else {
            PolicyKind::RANDOM
        };
        let uniform = uniform.build(seed, &env.config().episode);
        let heuristic = HeuristicPolicy::new(&env.config().episode.approaches);
        let metrics = ActorMetrics::for_actor(settings.id);
        let reach = env.config().episode.reach_check.then(|| env.reach_check());
        Self {
            reach,
            window: NStepWindow::new(settings.n_step, settings.gamma),
            rng: ChaCha8Rng::seed_from_u64(seed),
            uniform,
            heuristic,
            progress: settings.resume,
            settings,
            env,
            policy,
            sink,
            weights,
            pending: Vec::new(),
            metrics,
        }
    }

    /// Runs one episode to its end and returns its metrics.
    pub fn run_episode(&mut self) -> anyhow::Result<EpisodeSummary> {
        let seed = episode_seed(self.settings.seed, self.settings.id, self.progress.episodes);
        let mut obs = self.env.reset(seed);
        self.window = NStepWindow::new(self.settings.n_step, self.settings.gamma);
        // A scene with no parcel left in W_I after settling is over before it starts.
        let empty = self.env.is_done();
        let mut frame = obs.frame()?;
        for step in (0u16..).take_while(|_| !empty) {
            self.refresh_weights();
            let mask = WorkspaceMask::from_bools(&self.env.pick_mask(&obs));
            let choice = self.choose(&obs, &frame, &mask);
            let result = self
                .env
                .step(choice.taken)
                .context("simulator step failed")?;
            let next_frame = result.observation.frame()?;
            let transition = Transition {
                obs: frame,
                next_obs: next_frame,
                next_mask: WorkspaceMask::from_bools(&self.env.pick_mask(&result.observation)),
                reward: result.reward,
                discount: if result.done { 0.0 } else { 1.0 },
                priority: f32::NAN,
                action: choice.chosen.flat() as u16,
                step,
                actor_id: self.settings.id,
                episode_id: self.progress.episodes,
                weight_version: self.policy.version(),
            };
            for mut ready in self.window.push(transition) {
                ready.priority = self.policy.initial_priority(&ready);
                self.pending.push(ready);
            }
            if let Some(error) = self.policy.take_error() {
                return Err(error.context("the actor's network failed"));
            }
            self.progress.env_steps += 1;
            self.metrics.env_steps.inc();
            if self.pending.len() >= self.settings.send_batch || result.done {
                let sending = Instant::now();
                self.sink
                    .send(&self.pending)
                    .context("cannot send transitions to the replay")?;
                self.metrics
                    .send_seconds
                    .inc_by(sending.elapsed().as_secs_f64());
                self.pending.clear();
            }
            if result.done {
                break;
            }
            obs = result.observation;
            frame = next_frame;
        }
        self.progress.episodes += 1;
        let summary = self.env.summary().clone();
        self.metrics.record_episode(&summary);
        Ok(summary)
    }

    /// Episodes and steps so far (including those before a restart).
    pub fn progress(&self) -> ActorProgress {
        self.progress
    }

    /// Version of the weights the actor acts with.
    pub fn weights_version(&self) -> u64 {
        self.policy.version()
    }

    /// The action to store and the pick to take for it: they differ where the episode
    /// aims its picks ([`unload_sim::config::EpisodeConfig::aim`]).
    fn choose(
        &mut self,
        obs: &Observation,
        frame: &[u8; OBS_BYTES],
        mask: &WorkspaceMask,
    ) -> Reached {
        if self.progress.env_steps < self.settings.random_steps {
            // The draw only where the share is set: the paper's phase keeps its stream.
            let share = self.settings.heuristic_warmup;
            if share > 0.0 && self.rng.random_bool(share) {
                return self.heuristic_pick(obs);
            }
            return Reached::as_is(self.uniform.act_in(&self.env, obs));
        }
        match &mut self.reach {
            Some(reach) => self.policy.explore_reachable(
                obs,
                frame,
                mask,
                &mut self.rng,
                reach,
                &self.heuristic,
            ),
            None => {
                let action = self.policy.explore(frame, mask, &mut self.rng);
                Reached::as_is(Action::from_flat(usize::from(action)))
            }
        }
    }

    /// The heuristic's pick: with the reach check, its first candidate the arm reaches
    /// (the candidate stored, its aim taken), as the learned policy's picks are.
    fn heuristic_pick(&mut self, obs: &Observation) -> Reached {
        self.heuristic.reached(obs, self.reach.as_mut())
    }

    /// Loads newer weights if there are any. Weights that cannot be read or loaded are
    /// refused (logged and counted): the actor keeps acting with what it has.
    fn refresh_weights(&mut self) {
        let loaded = self.weights.load_newer(&mut self.policy);
        self.metrics
            .weights_version
            .set(self.policy.version() as i64);
        if let Err(error) = loaded {
            self.metrics.weights_refused.inc();
            eprintln!(
                "actor {}: refused new weights, acting on with version {}: {error:#}",
                self.settings.id,
                self.policy.version()
            );
        }
    }
}

/// The reset seed of episode `episode` of actor `actor`: a training seed, never one of
/// the held-out evaluation seeds ([`unload_sim::seeds`]).
pub fn episode_seed(seed: u64, actor: u32, episode: u64) -> u64 {
    // SplitMix64 finaliser over the three parts: distinct, well-mixed seeds.
    let mut z = seed ^ (u64::from(actor) << 48) ^ episode.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    unload_sim::seeds::training(z ^ (z >> 31))
}
