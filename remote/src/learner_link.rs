//! A remote learner's ends: [`ZenohLearner`] (batches from the head's replay and
//! priorities back, through the bridge) and [`ZenohWeightsOut`] (its weights to the
//! bridge, which republishes them to every actor). A head that stays silent longer
//! than the wait is an error, as for a replay that stays silent over iceoryx2.

use std::sync::Arc;
use std::time::{Duration, Instant};

use unload_networks::PolicyWeights;
use unload_replay::{Batch, LearnerReplayClient, SampleKey, Shutdown};
use zenoh::bytes::ZBytes;

use super::link::{Answer, HeadLink, Pending};
use super::sink::process_token;
use super::wire::{LearnerMessage, LearnerRequest, MAX_WAIT_MS, Refusal, SampleAsk, decode_batch};
use unload_actors::weights_source::WeightsPublisher;
use unload_launcher::training_config::TrainConfig;

/// What both ends share: the link, who we are, and how long the head may be silent.
#[derive(Clone)]
pub struct LearnerLink {
    link: Arc<HeadLink>,
    fingerprint: u64,
    token: u64,
    timeout: Duration,
    wait: Duration,
    shutdown: Shutdown,
}

impl LearnerLink {
    /// The ends of a learner of the run of `config` over `link`; a head silent for
    /// longer than `wait` is an error.
    pub fn new(
        link: Arc<HeadLink>,
        config: &TrainConfig,
        wait: Duration,
        shutdown: Shutdown,
    ) -> Self {
        Self {
            link,
            shutdown,
            fingerprint: super::wire::run_fingerprint(config),
            token: process_token(),
            timeout: Duration::from_secs(config.remote.request_timeout_s),
            wait,
        }
    }

    /// `message` as this learner's request, and the bridge service it goes to.
    fn encode(&self, message: LearnerMessage<'_>) -> (String, Vec<u8>) {
        let service = format!("learner/{}", message.service());
        let request = LearnerRequest {
            token: self.token,
            message,
        };
        (service, request.encode(self.fingerprint))
    }

    /// Sends `message` until answered: `Ok(bytes)`; a refusal other than a busy slot
    /// or a replay restart is an error, and so is silence or a busy slot for longer
    /// than the wait.
    fn request(&self, message: LearnerMessage<'_>, timeout: Duration) -> anyhow::Result<Vec<u8>> {
        let (service, payload) = self.encode(message);
        let payload = ZBytes::from(payload);
        let started = Instant::now();
        loop {
            let answer = self
                .link
                .ask(&service, payload.clone(), timeout)
                .answer_unless(&self.shutdown);
            let why = match answer {
                Answer::Ok(bytes) => return Ok(bytes),
                Answer::Refused(
                    Some(r @ (Refusal::LearnerTaken | Refusal::ReplayUnavailable)),
                    why,
                ) => {
                    format!("the head refused ({}): {why}", r.label())
                }
                Answer::Refused(refusal, why) => anyhow::bail!(
                    "the head refused the learner's {service} ({}): {why}",
                    refusal.map_or("unknown", Refusal::label)
                ),
                Answer::Silent => format!(
                    "no answer to {service} from {} (is the head started with --remote-learner?)",
                    self.link.endpoint
                ),
            };
            anyhow::ensure!(
                started.elapsed() < self.wait,
                "gave up after {:?}: {why}",
                self.wait
            );
            anyhow::ensure!(!self.shutdown.requested(), "stopped while retrying: {why}");
            eprintln!("learner: {why}; retrying");
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

/// A remote learner's [`LearnerReplayClient`]. As soon as it has a batch it asks for
/// the next one, so the head gathers and sends it while the learner updates (with the
/// head's own prefetch, that batch is drawn two updates before its priorities arrive).
pub struct ZenohLearner {
    link: LearnerLink,
    /// The next batch asked for: its size, and the answer to come.
    next: Option<(usize, Pending)>,
}

impl ZenohLearner {
    /// A learner client over `link`.
    pub fn new(link: LearnerLink) -> Self {
        Self { link, next: None }
    }

    /// The sample request for `batch_size` within `timeout`, and how long to wait for
    /// its answer.
    fn ask(
        &self,
        batch_size: usize,
        timeout: Duration,
    ) -> anyhow::Result<(LearnerMessage<'static>, Duration)> {
        let ask = SampleAsk {
            batch_size: u32::try_from(batch_size)?,
            wait_ms: (timeout.as_millis() as u32).min(MAX_WAIT_MS),
        };
        Ok((LearnerMessage::Sample(ask), self.link.timeout + timeout))
    }
}

impl LearnerReplayClient for ZenohLearner {
    fn sample_into(
        &mut self,
        batch_size: usize,
        timeout: Duration,
        out: &mut Batch,
    ) -> anyhow::Result<bool> {
        let prefetched = match self.next.take() {
            Some((size, pending)) if size == batch_size => {
                match pending.answer_unless(&self.link.shutdown) {
                    Answer::Ok(bytes) => Some(bytes),
                    // Asked anew below, with the retries of `request`.
                    _ => None,
                }
            }
            _ => None,
        };
        let bytes = match prefetched {
            Some(bytes) => bytes,
            None => {
                let (message, wait) = self.ask(batch_size, timeout)?;
                self.link.request(message, wait)?
            }
        };
        if bytes.is_empty() {
            return Ok(false);
        }
        decode_batch(&bytes, batch_size, out)
            .map_err(|e| anyhow::anyhow!("a batch from the head: {e}"))?;
        let (message, wait) = self.ask(batch_size, timeout)?;
        let (service, message) = self.link.encode(message);
        self.next = Some((
            batch_size,
            self.link.link.ask(&service, ZBytes::from(message), wait),
        ));
        Ok(true)
    }

    fn update_priorities(&mut self, keys: &[SampleKey], priorities: &[f32]) -> anyhow::Result<()> {
        let message = LearnerMessage::Priorities {
            keys: keys.into(),
            priorities: priorities.into(),
        };
        self.link.request(message, self.link.timeout)?;
        Ok(())
    }
}

/// A remote learner's [`WeightsPublisher`]: bf16 on the wire unless
/// `remote.weights_fp32`.
pub struct ZenohWeightsOut {
    /// The link to the head.
    pub link: LearnerLink,
    /// Send fp32 values.
    pub fp32: bool,
}

impl WeightsPublisher for ZenohWeightsOut {
    fn publish(&mut self, weights: PolicyWeights) -> anyhow::Result<()> {
        let blob = if self.fp32 {
            weights.to_bytes()
        } else {
            weights.to_bytes_bf16()
        };
        self.link
            .request(LearnerMessage::Publish(&blob), self.link.timeout)?;
        Ok(())
    }
}
