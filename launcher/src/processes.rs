//! The roles of a multi-process run: actor processes and one learner process that
//! reach a `unload replay` service over iceoryx2 (transitions, batches, weights). The
//! same [`Actor`] and [`LearnerLoop`] as the single-process mode.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use unload_actors::policy::ActorPolicy;
use unload_networks::checkpoint_exists;
use unload_replay::transport::ipc::{IpcLearner, IpcSink};
use unload_replay::{LearnerReplayClient, Shutdown, TransitionSink};
use unload_sim::UnloadEnv;

use crate::builder::start_learner;
use crate::start_failure::start_failed;
use crate::training_config::TrainConfig;
use crate::weights_ipc::{IpcWeightsIn, IpcWeightsOut};
use unload_actors::actor::{Actor, ActorProgress, ActorSettings};
use unload_actors::weights_source::{WeightsPublisher, WeightsSource};
use unload_learner::learning_loop::{LearnerLoop, TrainSummary};

/// What an actor process did (all its incarnations, when it keeps a state file).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ActorProcessSummary {
    /// The actor's id.
    pub id: u32,
    /// Episodes finished.
    pub episodes: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Successful picks in this incarnation.
    pub picks: u64,
    /// Version of the weights acted with at the end.
    pub weights_version: u64,
}

/// An actor process: who it is and where it keeps its progress.
#[derive(Clone, Debug)]
pub struct ActorRole {
    /// Actor id (unique in the run).
    pub id: u32,
    /// Seed of the run (episode seeds derive from it, the id and the episode number).
    pub seed: u64,
    /// A file holding [`ActorProgress`], rewritten after every episode, so a restarted
    /// actor continues its episode numbering.
    pub state: Option<PathBuf>,
}

/// Reads an actor's progress file (none yet: a fresh actor).
pub fn read_actor_progress(path: &Path) -> anyhow::Result<ActorProgress> {
    match std::fs::read(path) {
        Ok(bytes) => serde_json::from_slice(&bytes).with_context(|| {
            format!(
                "corrupt actor state {}: delete it to restart this actor's episode numbering",
                path.display()
            )
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(ActorProgress::default()),
        Err(e) => Err(e).with_context(|| format!("cannot read {}", path.display())),
    }
}

fn write_actor_progress(path: &Path, progress: ActorProgress) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, serde_json::to_vec(&progress)?)
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("cannot write actor state {}", path.display()))
}

/// Plays episodes until `shutdown` (checked between episodes), sending transitions to
/// the replay service and acting with the newest weights the learner published
/// (waits up to `wait` for the replay and the first weights).
pub fn run_actor_process(
    config: &TrainConfig,
    role: &ActorRole,
    shutdown: &Shutdown,
    wait: Duration,
) -> anyhow::Result<ActorProcessSummary> {
    unload_networks::device::set_cpu_threads(1);
    let sink = IpcSink::connect(&config.replay, shutdown.clone(), wait)?;
    let weights = IpcWeightsIn::open(&config.replay.service)?;
    run_actor_with(config, role, shutdown, wait, sink, weights)
}

/// [`run_actor_process`] over any transport: resumes `role`'s progress, waits up to
/// `wait` for the first weights from `weights`, then plays until `shutdown`.
pub fn run_actor_with(
    config: &TrainConfig,
    role: &ActorRole,
    shutdown: &Shutdown,
    wait: Duration,
    sink: impl TransitionSink,
    weights: impl WeightsSource,
) -> anyhow::Result<ActorProcessSummary> {
    let resume = match &role.state {
        Some(path) => read_actor_progress(path).map_err(start_failed)?,
        None => ActorProgress::default(),
    };
    let started = Instant::now();
    let first = loop {
        match weights.newer_than(u64::MAX) {
            Ok(Some(first)) => break first,
            Ok(None) => {}
            Err(error) => eprintln!("actor {}: {error:#}; waiting for the next version", role.id),
        }
        if shutdown.requested() {
            // Stopped before it could act: a clean stop, nothing played.
            return Ok(ActorProcessSummary {
                id: role.id,
                episodes: resume.episodes,
                env_steps: resume.env_steps,
                picks: 0,
                weights_version: 0,
            });
        }
        anyhow::ensure!(
            started.elapsed() < wait,
            "no weights were published within {wait:?}: is `unload learner` running on this replay?"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let settings = ActorSettings::of(config.agent(), role.id, role.seed, resume);
    play(config, settings, sink, weights, &first, role, shutdown)
}

fn play(
    config: &TrainConfig,
    settings: ActorSettings,
    sink: impl TransitionSink,
    weights: impl WeightsSource,
    first: &unload_networks::PolicyWeights,
    role: &ActorRole,
    shutdown: &Shutdown,
) -> anyhow::Result<ActorProcessSummary> {
    let policy = ActorPolicy::new(&config.actor_learner_config(settings.id), first)?;
    let env = UnloadEnv::new(config.env.env_config())?;
    let id = settings.id;
    let mut actor = Actor::new(settings, env, policy, sink, weights);
    let mut picks = 0;
    let mut version = actor.weights_version();
    while !shutdown.requested() {
        if let Some(path) = &role.state {
            // Claimed before it is played: a restarted actor goes on with the next
            // episode, so the part of this one already delivered is never sent twice.
            let progress = actor.progress();
            let claimed = ActorProgress {
                episodes: progress.episodes + 1,
                ..progress
            };
            write_actor_progress(path, claimed)?;
        }
        let episode = match actor.run_episode() {
            Ok(episode) => episode,
            // Stopped while waiting to deliver: the unfinished episode is dropped.
            Err(_) if shutdown.requested() => break,
            Err(error) => return Err(error),
        };
        picks += episode.picks as u64;
        if let Some(path) = &role.state {
            write_actor_progress(path, actor.progress())?;
        }
        if actor.weights_version() != version {
            version = actor.weights_version();
            eprintln!("actor {id}: acting with weights version {version}");
        }
        eprintln!(
            "actor {id}: episode {} picks {}/{} return {:.2}",
            actor.progress().episodes,
            episode.picks,
            episode.parcels,
            episode.episode_return
        );
    }
    let progress = actor.progress();
    Ok(ActorProcessSummary {
        id,
        episodes: progress.episodes,
        env_steps: progress.env_steps,
        picks,
        weights_version: actor.weights_version(),
    })
}

/// A learner process: where it keeps its run and how it starts.
#[derive(Clone, Debug)]
pub struct LearnerRole {
    /// Run directory: `checkpoint/`, `metrics.csv`, `curves.png`.
    pub out: PathBuf,
    /// Seed of the run: network init and evaluation seeds.
    pub seed: u64,
    /// Continue from `out/checkpoint` when it exists (a restarted learner).
    pub resume_if_present: bool,
}

/// The learner process: trains from the replay service until the system has taken
/// the schedule's env steps (or shutdown), writing `out/checkpoint`,
/// `out/metrics.csv` and `out/curves.png` of `role`.
pub fn run_learner_process(
    config: &TrainConfig,
    role: &LearnerRole,
    shutdown: &Shutdown,
    wait: Duration,
) -> anyhow::Result<TrainSummary> {
    let connect = || {
        let client = IpcLearner::connect(&config.replay, shutdown.clone(), wait)?;
        Ok((client, IpcWeightsOut::open(&config.replay.service)?))
    };
    run_learner_with(config, role, connect, shutdown)
}

/// [`run_learner_process`] over any transport: `connect` gives the replay client and
/// the weights publisher once the learner is built.
pub fn run_learner_with<C: LearnerReplayClient, P: WeightsPublisher>(
    config: &TrainConfig,
    role: &LearnerRole,
    connect: impl FnOnce() -> anyhow::Result<(C, P)>,
    shutdown: &Shutdown,
) -> anyhow::Result<TrainSummary> {
    let out = role.out.as_path();
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let checkpoint = out.join("checkpoint");
    let resume = (role.resume_if_present && checkpoint_exists(&checkpoint)).then_some(checkpoint);
    // The replay's snapshot belongs to the replay process: only the checkpoint counts.
    let mut own = config.clone();
    own.replay.service.snapshot_path = PathBuf::new();
    let (mut learner, state) =
        start_learner(&own, out, resume.as_deref(), role.seed).map_err(start_failed)?;
    eprintln!(
        "learner: {} at {} updates, {} env steps",
        if resume.is_some() {
            "resumed"
        } else {
            "started"
        },
        learner.updates(),
        state.env_steps
    );
    let (mut client, mut weights) = connect()?;
    LearnerLoop {
        config: config.agent(),
        client: &mut client,
        weights: &mut weights,
        out,
        shutdown,
    }
    .run(&mut learner, state)
}
