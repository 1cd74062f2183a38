//! iceoryx2 transport between processes: zero-copy shared-memory payloads of
//! [`Transition`]s (actors -> service) and [`BatchItem`]s (service -> learner).
//!
//! Services, all under the prefix `service.name`, all with explicit limits:
//! - `transitions`: actors publish `[Transition]` chunks with a [`ChunkHeader`]
//!   (sender token, sequence number); lossless (no safe overflow), so a slow service
//!   makes actors wait instead of dropping data.
//! - `acks`: the service answers hellos and flushes with the count received (lossy:
//!   a dead actor must never block the service; both messages are retried).
//! - `requests` / `updates`: the learner's sample requests and priority updates.
//! - `batches`: the service's answers, one `[BatchItem]` per request.
//!
//! Handling of iceoryx2 0.10's traps: every sender waits at most `send_retry_ms` on a
//! full receiver (backpressure handler), then cleans up dead nodes and retries only if
//! the receiver still exists, so `kill -9` of any peer blocks nobody; the service
//! cleans dead nodes every `dead_node_check_ms`; a client only sends data after a
//! hello round trip (a subscriber can miss what was sent before its first receive);
//! send() updates connections, so late joiners are seen; nodes leave signals to us.

use std::collections::HashMap;
use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo, LoanError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    Builder as PubSubBuilder, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSub;
use iceoryx2::service::port_factory::publisher::PortFactoryPublisher;

use super::{LearnerReplayClient, SampleRequest, ServerTransport, TransitionSink};
use crate::config::ServiceConfig;
use crate::prioritized_replay::{BatchWriter, SampledTransition};
use crate::{Batch, OBS_BYTES, SampleKey, Transition, WorkspaceMask};

type Svc = ipc_threadsafe::Service;

// SAFETY: plain `repr(C)` data without pointers or references; every bit pattern of
// the fields is valid.
unsafe impl ZeroCopySend for Transition {}
// SAFETY: as above.
unsafe impl ZeroCopySend for WorkspaceMask {}
// SAFETY: as above.
unsafe impl ZeroCopySend for SampleKey {}

/// What a chunk on `transitions` carries.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct ChunkHeader {
    /// Random token of the sending sink (one per actor connection).
    pub sender: u64,
    /// Transitions this sender sent before this chunk.
    pub seq: u64,
    /// [`ChunkHeader::DATA`], [`ChunkHeader::HELLO`] or [`ChunkHeader::FLUSH`].
    pub kind: u64,
}

impl ChunkHeader {
    /// The chunk holds transitions.
    pub const DATA: u64 = 0;
    /// A new sender asks for an ack before sending data.
    pub const HELLO: u64 = 1;
    /// The sender asks for an ack of everything it sent.
    pub const FLUSH: u64 = 2;
}

/// The service's answer to a hello or a flush.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct Ack {
    /// The sender it answers.
    pub sender: u64,
    /// Transitions received from that sender.
    pub received: u64,
}

/// A learner's request on `requests`; `batch_size` 0 is a hello.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct RequestMsg {
    /// Echoed in the answer's [`BatchHeader`].
    pub id: u64,
    /// Transitions wanted.
    pub batch_size: u64,
}

/// One priority update on `updates`.
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct PriorityUpdate {
    /// The sampled transition.
    pub key: SampleKey,
    /// Its new priority.
    pub priority: f32,
}

/// Header of an answer on `batches`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct BatchHeader {
    /// The request answered.
    pub request_id: u64,
}

/// One sampled transition in shared memory.
#[derive(Clone, Copy, Debug, ZeroCopySend)]
#[repr(C)]
pub struct BatchItem {
    /// Observation s.
    pub obs: [u8; OBS_BYTES],
    /// Observation s'.
    pub next_obs: [u8; OBS_BYTES],
    /// Workspace mask of s'.
    pub next_mask: WorkspaceMask,
    /// Key for a priority update.
    pub key: SampleKey,
    /// Importance-sampling weight.
    pub weight: f32,
    /// Reward.
    pub reward: f32,
    /// Discount.
    pub discount: f32,
    /// Action pixel index.
    pub action: u16,
}

/// The iceoryx2 services of one replay, opened or created with the config's limits.
struct Services {
    node: Node<Svc>,
    transitions: PubSub<Svc, [Transition], ChunkHeader>,
    acks: PubSub<Svc, Ack, ()>,
    requests: PubSub<Svc, RequestMsg, ()>,
    updates: PubSub<Svc, [PriorityUpdate], ()>,
    batches: PubSub<Svc, [BatchItem], BatchHeader>,
    config: ServiceConfig,
}

/// Peers per service besides the actors: the service, a learner, and one spare each
/// for a restarting process whose dead node is not cleaned up yet.
const SPARE: usize = 4;

fn name(config: &ServiceConfig, topic: &str) -> anyhow::Result<ServiceName> {
    let full = format!("{}/{topic}", config.name);
    ServiceName::new(&full)
        .map_err(|e| anyhow::anyhow!("bad iceoryx2 service name {full:?}: {e:?}"))
}

/// Peer and queue limits of one service.
struct Limits {
    /// Lossy: a full subscriber queue drops its oldest sample instead of blocking.
    safe_overflow: bool,
    publishers: usize,
    subscribers: usize,
    /// Samples a subscriber queues.
    buffer: usize,
}

/// Opens or creates the service `topic` of `config` with `limits` (no history, two
/// borrowed samples per subscriber, room for every actor's node); `open` is the
/// builder's `open_or_create`, which iceoryx2 defines apart for slices.
fn open_topic<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    node: &Node<Svc>,
    config: &ServiceConfig,
    topic: &str,
    limits: Limits,
    open: impl FnOnce(
        PubSubBuilder<P, H, Svc>,
    ) -> Result<PubSub<Svc, P, H>, PublishSubscribeOpenOrCreateError>,
) -> anyhow::Result<PubSub<Svc, P, H>> {
    let builder = node
        .service_builder(&name(config, topic)?)
        .publish_subscribe::<P>()
        .user_header::<H>()
        .enable_safe_overflow(limits.safe_overflow)
        .max_publishers(limits.publishers)
        .max_subscribers(limits.subscribers)
        .max_nodes(config.max_actors + SPARE)
        .history_size(0)
        .subscriber_max_buffer_size(limits.buffer)
        .subscriber_max_borrowed_samples(2);
    open(builder).with_context(|| {
        format!(
            "cannot open iceoryx2 service {}/{topic} (a replay with other limits may be using this name; pick another service.name)",
            config.name
        )
    })
}

/// Whether anyone subscribes to `service`.
fn has_subscribers<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    service: &PubSub<Svc, P, H>,
) -> bool {
    service.dynamic_config().number_of_subscribers() > 0
}

/// Sends a sample of no items with `header`; the outer error is the failed loan.
fn send_header_only<P: Debug + ZeroCopySend, H: Debug + Default + ZeroCopySend>(
    publisher: &Publisher<Svc, [P], H>,
    header: H,
) -> Result<Result<usize, SendError>, LoanError> {
    let mut sample = publisher.loan_slice_uninit(0)?;
    *sample.user_header_mut() = header;
    // SAFETY: a slice of length 0 has nothing to initialise.
    Ok(unsafe { sample.assume_init() }.send())
}

/// Calls `send` every 20 ms until `answered` says the answer came (true) or `timeout`
/// passes (false).
fn resend_until_answered(
    timeout: Duration,
    mut send: impl FnMut() -> anyhow::Result<()>,
    mut answered: impl FnMut() -> anyhow::Result<bool>,
) -> anyhow::Result<bool> {
    let deadline = Instant::now() + timeout;
    let mut next_send = Instant::now();
    let answer = poll_until(deadline, || {
        if Instant::now() >= next_send {
            send()?;
            next_send = Instant::now() + Duration::from_millis(20);
        }
        Ok(answered()?.then_some(()))
    })?;
    Ok(answer.is_some())
}

impl Services {
    fn open(config: &ServiceConfig) -> anyhow::Result<Self> {
        // iceoryx2 warns at every process start that it uses its default config;
        // errors still show, and IOX2_LOG_LEVEL overrides.
        static QUIET: std::sync::Once = std::sync::Once::new();
        QUIET.call_once(|| set_log_level_from_env_or(LogLevel::Error));
        let node = NodeBuilder::new()
            // Signals are the process's business (see `crate::signal`): iceoryx2's own
            // handling swallows SIGTERM after the first wait.
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .context("cannot create an iceoryx2 node (is /dev/shm writable?)")?;
        let actors = config.max_actors + SPARE;
        let lossless = |publishers, subscribers, buffer| Limits {
            safe_overflow: false,
            publishers,
            subscribers,
            buffer,
        };
        let transitions = open_topic::<[Transition], ChunkHeader>(
            &node,
            config,
            "transitions",
            lossless(actors, SPARE, config.actor_queue),
            |b| b.open_or_create(),
        )?;
        let acks = open_topic::<Ack, ()>(
            &node,
            config,
            "acks",
            Limits {
                safe_overflow: true,
                ..lossless(SPARE, actors, 16)
            },
            |b| b.open_or_create(),
        )?;
        let requests = open_topic::<RequestMsg, ()>(
            &node,
            config,
            "requests",
            lossless(SPARE, SPARE, 16),
            |b| b.open_or_create(),
        )?;
        let updates = open_topic::<[PriorityUpdate], ()>(
            &node,
            config,
            "updates",
            lossless(SPARE, SPARE, 16),
            |b| b.open_or_create(),
        )?;
        let batches = open_topic::<[BatchItem], BatchHeader>(
            &node,
            config,
            "batches",
            lossless(SPARE, SPARE, 4),
            |b| b.open_or_create(),
        )?;
        Ok(Self {
            node,
            transitions,
            acks,
            requests,
            updates,
            batches,
            config: config.clone(),
        })
    }

    /// Sets up a publisher with one loan that waits up to `send_retry_ms` on a full
    /// receiver, then does `then`, so the caller can check whether the receiver is still
    /// alive.
    fn give_up_after<'f, P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
        &self,
        builder: PortFactoryPublisher<'f, Svc, P, H>,
        then: BackpressureAction,
    ) -> PortFactoryPublisher<'f, Svc, P, H> {
        let limit = Duration::from_millis(self.config.send_retry_ms);
        builder
            .max_loaned_samples(1)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if info.elapsed_time < limit {
                    BackpressureAction::Retry
                } else {
                    then
                }
            })
    }

    fn cleanup_dead_nodes(&self) {
        self.node.try_cleanup_dead_nodes();
    }
}

/// A token no other sink or learner uses.
fn token() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    (u64::from(std::process::id()) << 32)
        ^ nanos.rotate_left(17)
        ^ n.wrapping_mul(0x9E37_79B9_7F4A_7C15)
}

/// Sends one sample built by `make`; on a full receiver that does not drain (or a
/// dead one), cleans dead nodes and retries while `alive()` says the receiver exists.
/// Returns false when no receiver is left.
fn deliver(
    services: &Services,
    alive: &dyn Fn() -> bool,
    mut send: impl FnMut() -> Result<usize, SendError>,
) -> anyhow::Result<bool> {
    loop {
        match send() {
            Ok(n) if n > 0 => return Ok(true),
            Ok(_) | Err(SendError::UnableToDeliver) => {
                services.cleanup_dead_nodes();
                if !alive() {
                    return Ok(false);
                }
            }
            Err(e) => return Err(anyhow::anyhow!("iceoryx2 send failed: {e:?}")),
        }
    }
}

/// Polls `ready` every 20 us-1 ms until it returns `Some` or `deadline` passes.
fn poll_until<T>(
    deadline: Instant,
    mut ready: impl FnMut() -> anyhow::Result<Option<T>>,
) -> anyhow::Result<Option<T>> {
    let mut idle = 0u32;
    loop {
        if let Some(v) = ready()? {
            return Ok(Some(v));
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        idle += 1;
        if idle < 64 {
            std::thread::yield_now();
        } else {
            std::thread::sleep(Duration::from_micros(if idle < 1000 { 20 } else { 500 }));
        }
    }
}

/// Actor end: publishes transitions to the replay service.
pub struct IpcSink {
    services: Services,
    publisher: Publisher<Svc, [Transition], ChunkHeader>,
    acks: Subscriber<Svc, Ack, ()>,
    sender: u64,
    seq: u64,
    connect_timeout: Duration,
}

impl IpcSink {
    /// Connects to the replay service named in `config` (waiting up to `timeout` for
    /// it to answer a hello).
    pub fn connect(config: &ServiceConfig, timeout: Duration) -> anyhow::Result<Self> {
        let services = Services::open(config)?;
        let publisher = services
            .give_up_after(
                services
                    .transitions
                    .publisher_builder()
                    .initial_max_slice_len(config.actor_chunk),
                BackpressureAction::DiscardDataAndFail,
            )
            .create()
            .map_err(|e| anyhow::anyhow!("cannot publish to {}/transitions: {e:?} (more than service.max_actors actors?)", config.name))?;
        let acks = services
            .acks
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to acks: {e:?}"))?;
        let mut sink = Self {
            services,
            publisher,
            acks,
            sender: token(),
            seq: 0,
            connect_timeout: timeout,
        };
        sink.handshake()?;
        Ok(sink)
    }

    fn service_alive(&self) -> bool {
        has_subscribers(&self.services.transitions)
    }

    /// Sends `kind` until the service acks with at least `received`.
    fn round_trip(&mut self, kind: u64, received: u64, timeout: Duration) -> anyhow::Result<bool> {
        let (sender, seq) = (self.sender, self.seq);
        resend_until_answered(
            timeout,
            || {
                let _ = send_header_only(&self.publisher, ChunkHeader { sender, seq, kind })
                    .map_err(|e| anyhow::anyhow!("loan failed: {e:?}"))?;
                Ok(())
            },
            || {
                while let Some(ack) = self
                    .acks
                    .receive()
                    .map_err(|e| anyhow::anyhow!("ack receive failed: {e:?}"))?
                {
                    if ack.sender == sender && ack.received >= received {
                        return Ok(true);
                    }
                }
                Ok(false)
            },
        )
    }

    fn handshake(&mut self) -> anyhow::Result<()> {
        let seq = self.seq;
        anyhow::ensure!(
            self.round_trip(ChunkHeader::HELLO, 0, self.connect_timeout)?,
            "no replay service answered on {} within {:?}; start `unload replay` with the same service.name",
            self.services.config.name,
            self.connect_timeout
        );
        debug_assert_eq!(seq, self.seq);
        Ok(())
    }

    /// Waits until the service has received everything sent so far.
    pub fn flush(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let seq = self.seq;
        anyhow::ensure!(
            self.round_trip(ChunkHeader::FLUSH, seq, timeout)?,
            "the replay service did not confirm {seq} transitions within {timeout:?}"
        );
        Ok(())
    }

    /// Transitions sent so far.
    pub fn sent(&self) -> u64 {
        self.seq
    }
}

impl TransitionSink for IpcSink {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        for chunk in transitions.chunks(self.services.config.actor_chunk) {
            let header = ChunkHeader {
                sender: self.sender,
                seq: self.seq,
                kind: ChunkHeader::DATA,
            };
            let publisher = &self.publisher;
            // A blocked actor (the rate limiter holds inserts back) still stops on SIGTERM.
            let waiting = || self.service_alive() && !crate::signal::termination_requested();
            let delivered = deliver(&self.services, &waiting, || {
                let mut sample = publisher
                    .loan_slice_uninit(chunk.len())
                    .map_err(SendError::LoanError)?;
                *sample.user_header_mut() = header;
                sample.write_from_slice(chunk).send()
            })?;
            if !delivered {
                anyhow::ensure!(
                    !crate::signal::termination_requested(),
                    "interrupted by a signal; {} transitions were not delivered",
                    chunk.len()
                );
                anyhow::bail!(
                    "the replay service {} is gone; {} transitions were not delivered",
                    self.services.config.name,
                    chunk.len()
                );
            }
            self.seq += chunk.len() as u64;
        }
        Ok(())
    }
}

/// Learner end: asks the service for batches and sends priority updates.
pub struct IpcLearner {
    services: Services,
    requests: Publisher<Svc, RequestMsg, ()>,
    updates: Publisher<Svc, [PriorityUpdate], ()>,
    batches: Subscriber<Svc, [BatchItem], BatchHeader>,
    next_id: u64,
    pending: Option<SampleRequest>,
    scratch: Vec<PriorityUpdate>,
}

impl IpcLearner {
    /// Connects to the replay service named in `config` (waiting up to `timeout` for
    /// it to answer a hello).
    pub fn connect(config: &ServiceConfig, timeout: Duration) -> anyhow::Result<Self> {
        let services = Services::open(config)?;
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
                    .initial_max_slice_len(config.max_batch),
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
        let mut learner = Self {
            services,
            requests,
            updates,
            batches,
            next_id: token(),
            pending: None,
            scratch: Vec::new(),
        };
        let hello = learner.next_id;
        learner.next_id += 1;
        let answered = resend_until_answered(
            timeout,
            || {
                let _ = learner.requests.send_copy(RequestMsg {
                    id: hello,
                    batch_size: 0,
                });
                Ok(())
            },
            || {
                while let Some(sample) = learner
                    .batches
                    .receive()
                    .map_err(|e| anyhow::anyhow!("batch receive failed: {e:?}"))?
                {
                    if sample.user_header().request_id == hello {
                        return Ok(true);
                    }
                }
                Ok(false)
            },
        )?;
        anyhow::ensure!(
            answered,
            "no replay service answered on {} within {timeout:?}; start `unload replay` with the same service.name",
            config.name
        );
        Ok(learner)
    }
}

impl IpcLearner {
    fn request(&mut self, batch_size: usize) -> anyhow::Result<()> {
        let request = SampleRequest {
            id: self.next_id,
            batch_size,
        };
        self.next_id += 1;
        let msg = RequestMsg {
            id: request.id,
            batch_size: batch_size as u64,
        };
        let requests = &self.requests;
        let alive = || has_subscribers(&self.services.requests);
        if !deliver(&self.services, &alive, || requests.send_copy(msg))? {
            anyhow::bail!("the replay service {} is gone", self.services.config.name);
        }
        self.pending = Some(request);
        Ok(())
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
            "batch size {batch_size} is outside 1..={max} (service.max_batch)"
        );
        let deadline = Instant::now() + timeout;
        loop {
            if self.pending.is_none() {
                self.request(batch_size)?;
            }
            let pending = self.pending.expect("set above");
            let batches = &self.batches;
            let got = poll_until(deadline, || {
                while let Some(sample) = batches
                    .receive()
                    .map_err(|e| anyhow::anyhow!("batch receive failed: {e:?}"))?
                {
                    if sample.user_header().request_id == pending.id {
                        let items = sample.payload();
                        copy_items(items, out);
                        return Ok(Some(items.len()));
                    }
                }
                Ok(None)
            })?;
            match got {
                None => return Ok(false),
                Some(len) => {
                    self.pending = None;
                    if len == batch_size {
                        if self.services.config.learner_prefetch {
                            // The service gathers the next batch while this one is used.
                            self.request(batch_size)?;
                        }
                        return Ok(true);
                    }
                    // An older request of another size, or an empty answer: ask again.
                    if Instant::now() >= deadline {
                        return Ok(false);
                    }
                }
            }
        }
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
            let delivered = deliver(&self.services, &alive, || {
                updates
                    .loan_slice_uninit(chunk.len())
                    .map_err(SendError::LoanError)?
                    .write_from_slice(chunk)
                    .send()
            })?;
            anyhow::ensure!(
                delivered,
                "the replay service {} is gone",
                self.services.config.name
            );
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

/// What the service knows about one actor connection.
#[derive(Default)]
struct SenderState {
    /// Sequence number of the next expected transition.
    next: u64,
    received: u64,
}

/// Service end of the iceoryx2 transport.
pub struct IpcServer {
    services: Services,
    transitions: Subscriber<Svc, [Transition], ChunkHeader>,
    acks: Publisher<Svc, Ack, ()>,
    requests: Subscriber<Svc, RequestMsg, ()>,
    updates: Subscriber<Svc, [PriorityUpdate], ()>,
    batches: Publisher<Svc, [BatchItem], BatchHeader>,
    senders: HashMap<u64, SenderState>,
    lost: u64,
    idle_sleep: Duration,
    keys: Vec<SampleKey>,
    priorities: Vec<f32>,
}

impl IpcServer {
    /// Opens (or creates) the services named in `config` and subscribes as the replay.
    pub fn bind(config: &ServiceConfig) -> anyhow::Result<Self> {
        let services = Services::open(config)?;
        services.cleanup_dead_nodes();
        let busy = |what: &str, e: &dyn std::fmt::Debug| {
            anyhow::anyhow!(
                "cannot {what} on {}: {e:?} (is another replay service running with this service.name?)",
                config.name
            )
        };
        let transitions = services
            .transitions
            .subscriber_builder()
            .buffer_size(config.actor_queue)
            .create()
            .map_err(|e| busy("receive transitions", &e))?;
        let acks = services
            .acks
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| busy("send acks", &e))?;
        let requests = services
            .requests
            .subscriber_builder()
            .create()
            .map_err(|e| busy("receive requests", &e))?;
        let updates = services
            .updates
            .subscriber_builder()
            .create()
            .map_err(|e| busy("receive updates", &e))?;
        let batches = services
            .give_up_after(
                services
                    .batches
                    .publisher_builder()
                    .initial_max_slice_len(config.max_batch),
                // A learner that stopped reading (or was killed) loses the batch, nothing else.
                BackpressureAction::DiscardData,
            )
            .create()
            .map_err(|e| busy("send batches", &e))?;
        Ok(Self {
            services,
            transitions,
            acks,
            requests,
            updates,
            batches,
            senders: HashMap::new(),
            lost: 0,
            idle_sleep: Duration::from_micros(config.idle_sleep_us),
            keys: Vec::new(),
            priorities: Vec::new(),
        })
    }

    fn ack(&self, sender: u64) {
        let received = self.senders.get(&sender).map_or(0, |s| s.received);
        // Lossy service: never blocks; the actor repeats its hello/flush.
        let _ = self.acks.send_copy(Ack { sender, received });
    }
}

impl ServerTransport for IpcServer {
    fn receive_transitions(
        &mut self,
        insert: &mut dyn FnMut(&[Transition]),
    ) -> anyhow::Result<usize> {
        loop {
            let sample = match self.transitions.receive() {
                Ok(Some(sample)) => sample,
                Ok(None) => return Ok(0),
                // A peer's connection went bad (e.g. killed mid-send): skip it this round.
                Err(_) => return Ok(0),
            };
            let header = *sample.user_header();
            let state = self
                .senders
                .entry(header.sender)
                .or_insert_with(|| SenderState {
                    next: header.seq,
                    received: 0,
                });
            match header.kind {
                ChunkHeader::DATA => {
                    let payload = sample.payload();
                    if header.seq > state.next {
                        self.lost += header.seq - state.next;
                    }
                    state.next = header.seq + payload.len() as u64;
                    state.received += payload.len() as u64;
                    insert(payload);
                    return Ok(payload.len());
                }
                _ => {
                    drop(sample);
                    self.ack(header.sender);
                }
            }
        }
    }

    fn receive_priority_updates(
        &mut self,
        apply: &mut dyn FnMut(&[SampleKey], &[f32]),
    ) -> anyhow::Result<usize> {
        let mut n = 0;
        while let Ok(Some(sample)) = self.updates.receive() {
            self.keys.clear();
            self.priorities.clear();
            for u in sample.payload() {
                self.keys.push(u.key);
                self.priorities.push(u.priority);
            }
            apply(&self.keys, &self.priorities);
            n += self.keys.len();
        }
        Ok(n)
    }

    fn receive_sample_request(&mut self) -> anyhow::Result<Option<SampleRequest>> {
        while let Ok(Some(sample)) = self.requests.receive() {
            let msg = *sample.payload();
            let request = SampleRequest {
                id: msg.id,
                batch_size: msg.batch_size as usize,
            };
            if msg.batch_size == 0 {
                self.send_batch(&request, &mut |_| false)?;
                continue;
            }
            return Ok(Some(request));
        }
        Ok(None)
    }

    fn send_batch(
        &mut self,
        request: &SampleRequest,
        fill: &mut dyn FnMut(&mut dyn BatchWriter) -> bool,
    ) -> anyhow::Result<()> {
        let header = BatchHeader {
            request_id: request.id,
        };
        let len = request.batch_size;
        let mut sample = self
            .batches
            .loan_slice_uninit(len)
            .map_err(|e| anyhow::anyhow!("cannot loan a batch of {len}: {e:?}"))?;
        *sample.user_header_mut() = header;
        let mut writer = ShmWriter {
            items: sample.payload_mut(),
            written: 0,
        };
        let filled = fill(&mut writer) && writer.written == len;
        let result = if filled {
            // SAFETY: `fill` wrote all `len` items (checked through `written`).
            unsafe { sample.assume_init() }.send()
        } else {
            drop(sample);
            send_header_only(&self.batches, header)
                .map_err(|e| anyhow::anyhow!("cannot loan an empty batch: {e:?}"))?
        };
        match result {
            Ok(_) | Err(SendError::UnableToDeliver) => Ok(()),
            Err(e) => Err(anyhow::anyhow!("cannot send a batch: {e:?}")),
        }
    }

    fn wait(&mut self, timeout: Duration, _transitions: bool) {
        std::thread::sleep(timeout.min(self.idle_sleep));
    }

    fn housekeeping(&mut self) -> anyhow::Result<()> {
        self.services.cleanup_dead_nodes();
        Ok(())
    }

    fn lost(&self) -> u64 {
        self.lost
    }
}

/// Writes sampled transitions straight into a loaned shared-memory slice.
struct ShmWriter<'a> {
    items: &'a mut [MaybeUninit<BatchItem>],
    written: usize,
}

impl BatchWriter for ShmWriter<'_> {
    fn reserve(&mut self, len: usize) {
        assert!(
            len <= self.items.len(),
            "batch of {len} in a slice of {}",
            self.items.len()
        );
    }

    fn write(&mut self, index: usize, item: &SampledTransition<'_>) {
        let p = self.items[index].as_mut_ptr();
        // SAFETY: `p` points at one properly aligned, writable `BatchItem`; each field
        // is written through a raw pointer without reading or creating a reference to
        // uninitialised memory.
        unsafe {
            std::ptr::copy_nonoverlapping(
                item.obs.as_ptr(),
                (&raw mut (*p).obs).cast::<u8>(),
                OBS_BYTES,
            );
            std::ptr::copy_nonoverlapping(
                item.next_obs.as_ptr(),
                (&raw mut (*p).next_obs).cast::<u8>(),
                OBS_BYTES,
            );
            (&raw mut (*p).next_mask).write(*item.next_mask);
            (&raw mut (*p).key).write(item.key);
            (&raw mut (*p).weight).write(item.weight);
            (&raw mut (*p).reward).write(item.reward);
            (&raw mut (*p).discount).write(item.discount);
            (&raw mut (*p).action).write(item.action);
        }
        self.written += 1;
    }
}
