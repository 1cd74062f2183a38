//! The bridge's end of a remote learner (`unload bridge --remote-learner`, started by
//! `unload train --remote-learner`): one queryable on `unload/learner/*` and one
//! thread that owns the replay's iceoryx2 learner interface ([`IpcLearner`]: the
//! replay's rate limiter, priorities and counts stay the replay's) and the weights
//! publisher to the local actors ([`IpcWeightsOut`]; the bridge's `weights` service
//! then serves the same versions to remote actors). It answers:
//! - `learner/sample`: a batch from the replay (empty when none is ready in time);
//! - `learner/priorities`: priority updates for sampled keys;
//! - `learner/publish`: the learner's newest weights (checked against the run's
//!   network: names, shapes, finite values), republished over iceoryx2.
//!
//! One learner at a time: the first one's process token holds the slot until it has
//! been silent for `remote.actor_timeout_s`; another is refused (`learner_taken`).

use std::time::{Duration, Instant};

use unload_replay::transport::ipc::IpcLearner;
use unload_replay::{Batch, LearnerReplayClient, SampleKey, Shutdown};
use zenoh::query::Query;

use super::queries::{Queries, serve_queries};

use super::forwarder::{refuse, reply_ok};
use super::wire::{
    DecodeError, LearnerLimits, LearnerMessage, LearnerRequest, Refusal, SampleAsk, encode_batch,
    published_weights,
};
use unload_actors::weights_source::WeightsPublisher;
use unload_launcher::training_config::TrainConfig;
use unload_launcher::weights_ipc::IpcWeightsOut;

/// The key expression of the learner's services.
pub const LEARNER_KEYS: &str = "learner/*";

/// The remote learner now served: its token and when it was last heard from.
struct Slot {
    token: u64,
    last_seen: Instant,
}

/// The bridge's learner end.
pub struct LearnerHost {
    config: TrainConfig,
    limits: LearnerLimits,
    shutdown: Shutdown,
    wait: Duration,
    timeout: Duration,
    slot: Option<Slot>,
    /// Connected at the first sample request (waits for the replay).
    client: Option<IpcLearner>,
    weights: IpcWeightsOut,
    batch: Batch,
}

impl LearnerHost {
    /// The host of the run of `config`; waits up to `wait` for the replay.
    pub fn new(config: TrainConfig, shutdown: Shutdown, wait: Duration) -> anyhow::Result<Self> {
        Ok(Self {
            limits: LearnerLimits {
                fingerprint: super::wire::run_fingerprint(&config),
                max_batch: config.replay.service.max_batch,
                capacity: config.replay.replay.capacity,
            },
            weights: IpcWeightsOut::open(&config.replay.service)?,
            timeout: Duration::from_secs(config.remote.actor_timeout_s),
            config,
            shutdown,
            wait,
            slot: None,
            client: None,
            batch: Batch::default(),
        })
    }

    /// Answers `queryable` until shutdown.
    pub fn serve(mut self, queryable: Queries) {
        let shutdown = self.shutdown.clone();
        serve_queries("learner", &queryable, &shutdown, |query| {
            self.weights.serve_late_joiners();
            if let Some(query) = query {
                self.answer(&query);
            }
        });
    }

    fn answer(&mut self, query: &Query) {
        // Read where it lies (Zenoh's message limit bounds it), not copied.
        let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
        let service = query.key_expr().as_str().rsplit('/').next().unwrap_or("");
        let request = match LearnerRequest::decode(&bytes, &self.limits) {
            Ok(request) if request.message.service() == service => request,
            Ok(request) => {
                let why = format!(
                    "remote learner: a {} request sent to learner/{service}",
                    request.message.service()
                );
                return refuse(query, Refusal::Malformed, &why);
            }
            Err(error) => {
                let why = format!("remote learner: learner/{service}: {error}");
                return refuse(query, error.refusal(), &why);
            }
        };
        if let Err((refusal, why)) = self.admit(request.token) {
            return refuse(query, refusal, &why);
        }
        let answered = match request.message {
            LearnerMessage::Sample(ask) => self.sample(ask),
            LearnerMessage::Priorities { keys, priorities } => self.priorities(&keys, &priorities),
            LearnerMessage::Publish(blob) => self.publish(blob),
        };
        match answered {
            Ok(bytes) => reply_ok(query, bytes),
            Err((refusal, why)) => refuse(query, refusal, &format!("remote learner: {why}")),
        }
    }

    /// Checks that the learner of `token` holds (or may take) the slot.
    fn admit(&mut self, token: u64) -> Result<(), (Refusal, String)> {
        match &mut self.slot {
            Some(slot) if slot.token == token => {
                slot.last_seen = Instant::now();
                return Ok(());
            }
            Some(slot) if slot.last_seen.elapsed() < self.timeout => {
                let why = format!(
                    "another remote learner is connected (heard from {:.1} s ago); one learner at a time, the slot frees up after remote.actor_timeout_s = {} s of silence",
                    slot.last_seen.elapsed().as_secs_f64(),
                    self.timeout.as_secs()
                );
                return Err((Refusal::LearnerTaken, why));
            }
            Some(_) => eprintln!("bridge: the remote learner went silent; a new one takes over"),
            None => {}
        }
        eprintln!("bridge: remote learner {token:016x} connected");
        self.slot = Some(Slot {
            token,
            last_seen: Instant::now(),
        });
        Ok(())
    }

    fn client(&mut self) -> Result<&mut IpcLearner, (Refusal, String)> {
        if self.client.is_none() {
            let connected =
                IpcLearner::connect(&self.config.replay, self.shutdown.clone(), self.wait)
                    .map_err(|e| (Refusal::ReplayUnavailable, format!("{e:#}")))?;
            eprintln!("bridge: connected to the replay as its learner");
            self.client = Some(connected);
        }
        Ok(self.client.as_mut().expect("connected above"))
    }

    fn sample(&mut self, ask: SampleAsk) -> Result<Vec<u8>, (Refusal, String)> {
        let mut batch = std::mem::take(&mut self.batch);
        let sampled = self.client()?.sample_into(
            ask.batch_size as usize,
            Duration::from_millis(u64::from(ask.wait_ms)),
            &mut batch,
        );
        let answer = match sampled {
            Ok(true) => Ok(encode_batch(&batch, self.config.remote.lz4)),
            Ok(false) => Ok(Vec::new()),
            Err(error) => {
                // The replay is gone: connect again at the next request.
                self.client = None;
                Err((Refusal::ReplayUnavailable, format!("{error:#}")))
            }
        };
        self.batch = batch;
        answer
    }

    fn priorities(
        &mut self,
        keys: &[SampleKey],
        priorities: &[f32],
    ) -> Result<Vec<u8>, (Refusal, String)> {
        self.client()?
            .update_priorities(keys, priorities)
            .map_err(|e| (Refusal::ReplayUnavailable, format!("{e:#}")))?;
        Ok(Vec::new())
    }

    fn publish(&mut self, blob: &[u8]) -> Result<Vec<u8>, (Refusal, String)> {
        let weights = published_weights(blob, &self.config.learner.network)
            .map_err(|e: DecodeError| (e.refusal(), format!("weights: {e}")))?;
        self.weights
            .publish(weights)
            .map_err(|e| (Refusal::ReplayUnavailable, format!("{e:#}")))?;
        Ok(Vec::new())
    }
}
