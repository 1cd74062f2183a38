//! Learner end: asks the service for batches and sends priority updates. While it
//! waits it pings the service; an answer from a new incarnation (the replay
//! restarted) makes it send its request again, and a service that stays silent for
//! the connect timeout is an error.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, SendError};

use super::Svc;
use super::messages::{
    BatchHeader, BatchItem, PriorityUpdate, RequestMsg, STATUS_CONFIG_MISMATCH, STATUS_OK,
    STATUS_TOO_LARGE,
};
use super::services::{Services, deliver, has_subscribers, nap, poll_until, token};
use crate::config::ReplayConfig;
use crate::prioritized_replay::{BatchWriter, SampledTransition};
use crate::{Batch, LearnerReplayClient, SampleKey, SampleRequest, Shutdown};

/// How often a waiting learner checks that the service it waits for still exists.
const PING_EVERY: Duration = Duration::from_millis(500);
/// A request unanswered for this long is sent again.
const ASK_AGAIN_AFTER: Duration = Duration::from_secs(10);

/// Learner end: asks the service for batches and sends priority updates.
pub struct IpcLearner {
    services: Services,
    requests: Publisher<Svc, RequestMsg, ()>,
    updates: Publisher<Svc, [PriorityUpdate], ()>,
    batches: Subscriber<Svc, [BatchItem], BatchHeader>,
    /// Woken after each batch the replay sends (to any learner).
    wake: Listener<Svc>,
    /// Our requests' ids are `first_id..next_id`.
    first_id: u64,
    next_id: u64,
    pending: Option<SampleRequest>,
    /// When `pending` was sent.
    asked: Instant,
    scratch: Vec<PriorityUpdate>,
    fingerprint: u64,
    /// The replay process that answered last.
    incarnation: u64,
    /// When the oldest unanswered ping was sent.
    silent_since: Option<Instant>,
    next_ping: Instant,
    timeout: Duration,
    shutdown: Shutdown,
    reconnects: u64,
}

/// What one answer on `batches` meant.
enum Answer {
    /// The pending request's batch, copied into the caller's buffer.
    Batch,
    /// Anything else (a ping's answer, an old request's batch).
    Other,
}

impl IpcLearner {
    /// Connects to the replay service of `config` (waiting up to `timeout` for it to
    /// answer a hello; the same bound applies when it restarts later). A replay whose
    /// config differs in what matters refuses the connection.
    pub fn connect(
        config: &ReplayConfig,
        shutdown: Shutdown,
        timeout: Duration,
    ) -> anyhow::Result<Self> {
        let services = Services::open(&config.service)?;
        let requests = services
            .give_up_after(
                services.requests.publisher_builder(),
                BackpressureAction::DiscardDataAndFail,
            )
            .create()
            .map_err(|e| anyhow::anyhow!("cannot publish requests: {e:?}"))?;
        let updates = services
            .give_up_after(
                services
                    .updates
                    .publisher_builder()
                    .initial_max_slice_len(config.service.max_batch),
                BackpressureAction::DiscardDataAndFail,
            )
            .create()
            .map_err(|e| anyhow::anyhow!("cannot publish priority updates: {e:?}"))?;
        let batches = services
            .batches
            .subscriber_builder()
            .create()
            .map_err(|e| {
                anyhow::anyhow!("cannot subscribe to batches (another learner?): {e:?}")
            })?;
        // Listening before the first request, so no answer's notification is missed.
        let wake = services.learner_wake.listener()?;
        let first_id = token();
        let mut learner = Self {
            services,
            requests,
            updates,
            batches,
            wake,
            first_id,
            next_id: first_id,
            pending: None,
            asked: Instant::now(),
            scratch: Vec::new(),
            fingerprint: super::config_fingerprint(config),
            incarnation: 0,
            silent_since: None,
            next_ping: Instant::now(),
            timeout,
            shutdown,
            reconnects: 0,
        };
        let deadline = Instant::now() + timeout;
        let mut scratch = Batch::default();
        let answered = poll_until(deadline, || {
            learner.ping_if_due()?;
            learner.receive(&mut scratch)?;
            Ok(learner.silent_since.is_none().then_some(()))
        })?;
        anyhow::ensure!(
            answered.is_some(),
            "no replay service answered on {} within {timeout:?}; start `unload replay` with the same service.name",
            config.service.name
        );
        learner.reconnects = 0;
        Ok(learner)
    }

    /// Times the learner found a restarted service and re-sent its request.
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    fn send_request(&mut self, batch_size: usize) -> anyhow::Result<Option<u64>> {
        let id = self.next_id;
        self.next_id += 1;
        let msg = RequestMsg {
            id,
            batch_size: batch_size as u64,
            config: self.fingerprint,
        };
        let requests = &self.requests;
        let alive = || has_subscribers(&self.services.requests);
        let sent = deliver(&self.services, &alive, || requests.send_copy(msg))?;
        Ok(sent.then_some(id))
    }

    /// Sends a hello when a ping is due; notes when the service went silent.
    fn ping_if_due(&mut self) -> anyhow::Result<()> {
        let now = Instant::now();
        if now < self.next_ping {
            return Ok(());
        }
        self.next_ping = now + PING_EVERY;
        self.silent_since.get_or_insert(now);
        self.services.cleanup_dead_nodes();
        self.send_request(0)?;
        Ok(())
    }

    /// One look for the batch of `batch_size`: asks for it when nothing is pending,
    /// takes what the replay sent, pings a silent replay. True when `out` holds it.
    fn try_take(&mut self, batch_size: usize, out: &mut Batch) -> anyhow::Result<bool> {
        // An answer the service could not deliver is never sent again: ask anew
        // now and then (a late answer to the old id is ignored).
        if self.asked.elapsed() > ASK_AGAIN_AFTER {
            self.pending = None;
        }
        if self.pending.is_none()
            && let Some(id) = self.send_request(batch_size)?
        {
            self.pending = Some(SampleRequest { id, batch_size });
            self.asked = Instant::now();
        }
        if let Answer::Batch = self.receive(out)? {
            return Ok(true);
        }
        self.ping_if_due()?;
        if let Some(since) = self.silent_since {
            anyhow::ensure!(
                since.elapsed() < self.timeout || self.shutdown.requested(),
                "the replay service {} has not answered for {:?}; is `unload replay` running?",
                self.services.config.name,
                self.timeout
            );
        }
        Ok(false)
    }

    /// Takes every waiting answer; copies the pending request's batch into `out`.
    fn receive(&mut self, out: &mut Batch) -> anyhow::Result<Answer> {
        let mut answer = Answer::Other;
        while let Some(sample) = self
            .batches
            .receive()
            .map_err(|e| anyhow::anyhow!("batch receive failed: {e:?}"))?
        {
            let header = *sample.user_header();
            if !(self.first_id..self.next_id).contains(&header.request_id) {
                // Every learner-side subscriber gets every answer; another client's
                // (e.g. a refused learner's) is none of ours.
                continue;
            }
            match header.status {
                STATUS_CONFIG_MISMATCH => anyhow::bail!(
                    "the replay service {} refused this learner: its config (fingerprint {:016x}) differs from ours ({:016x}) in the replay, rate limiter, transport sizes or observation layout; start every role from the same config (the launcher writes DIR/config.toml)",
                    self.services.config.name,
                    header.config,
                    self.fingerprint
                ),
                STATUS_TOO_LARGE => anyhow::bail!(
                    "the replay service refused a batch larger than its service.max_batch = {}",
                    self.services.config.max_batch
                ),
                STATUS_OK => {}
                other => anyhow::bail!("the replay service answered with unknown status {other}"),
            }
            self.silent_since = None;
            if header.incarnation != self.incarnation {
                if self.incarnation != 0 {
                    // A new replay process: a request sent to the old one is gone.
                    eprintln!("learner: the replay service restarted; asking again");
                    self.reconnects += 1;
                    if self.pending.is_some_and(|p| p.id != header.request_id) {
                        self.pending = None;
                    }
                }
                self.incarnation = header.incarnation;
            }
            let Some(pending) = self.pending else {
                continue;
            };
            let items = sample.payload();
            if header.request_id == pending.id {
                self.pending = None;
                if items.len() == pending.batch_size {
                    copy_items(items, out);
                    out.progress = crate::ReplayProgress {
                        inserts: header.inserts,
                        episodes: header.episodes,
                    };
                    answer = Answer::Batch;
                }
            }
        }
        Ok(answer)
    }
}

impl LearnerReplayClient for IpcLearner {
    fn sample_into(
        &mut self,
        batch_size: usize,
        timeout: Duration,
        out: &mut Batch,
    ) -> anyhow::Result<bool> {
        let max = self.services.config.max_batch;
        anyhow::ensure!(
            (1..=max).contains(&batch_size),
            "batch size {batch_size} is outside 1..=service.max_batch = {max}"
        );
        if self.pending.is_some_and(|p| p.batch_size != batch_size) {
            self.pending = None;
        }
        let deadline = Instant::now() + timeout;
        loop {
            if self.try_take(batch_size, out)? {
                break;
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(false);
            }
            // Woken by the replay's next answer; 20 ms at most, so pings go on.
            let _ = nap(&self.wake, (deadline - now).min(Duration::from_millis(20)));
        }
        if self.services.config.learner_prefetch
            && let Some(id) = self.send_request(batch_size)?
        {
            // The service gathers the next batch while this one is used.
            self.pending = Some(SampleRequest { id, batch_size });
            self.asked = Instant::now();
        }
        Ok(true)
    }

    fn update_priorities(&mut self, keys: &[SampleKey], priorities: &[f32]) -> anyhow::Result<()> {
        anyhow::ensure!(
            keys.len() == priorities.len(),
            "{} keys but {} priorities",
            keys.len(),
            priorities.len()
        );
        self.scratch.clear();
        self.scratch.extend(
            keys.iter()
                .zip(priorities)
                .map(|(&key, &priority)| PriorityUpdate { key, priority }),
        );
        for chunk in self.scratch.chunks(self.services.config.max_batch) {
            let updates = &self.updates;
            let alive = || has_subscribers(&self.services.updates);
            // A replay that is gone loses these updates, nothing else: its restored
            // transitions keep the priorities they had.
            deliver(&self.services, &alive, || {
                updates
                    .loan_slice_uninit(chunk.len())
                    .map_err(SendError::LoanError)?
                    .write_from_slice(chunk)
                    .send()
            })?;
        }
        Ok(())
    }
}

fn copy_items(items: &[BatchItem], out: &mut Batch) {
    out.reserve(items.len());
    for (i, item) in items.iter().enumerate() {
        out.write(
            i,
            &SampledTransition {
                key: item.key,
                weight: item.weight,
                obs: &item.obs,
                next_obs: &item.next_obs,
                next_mask: &item.next_mask,
                action: item.action,
                reward: item.reward,
                discount: item.discount,
            },
        );
    }
}
