//! The iceoryx2 services of one replay, opened or created with explicit limits (the
//! defaults of iceoryx2 0.10 are lossy and tiny), and the send/poll helpers every end
//! uses.
//!
//! Nobody polls: whoever sends the replay something (an actor's transitions or hello,
//! the learner's request or priorities) then notifies its [`Wake`] event, and the
//! replay notifies the learner's after each batch.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::{BackpressureAction, BackpressureInfo, LoanError, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    Builder as PubSubBuilder, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::event::PortFactory as Event;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSub;
use iceoryx2::service::port_factory::publisher::PortFactoryPublisher;

use super::messages::{Ack, BatchHeader, BatchItem, ChunkHeader, PriorityUpdate, RequestMsg};
use super::{IpcNamespace, Svc};
use crate::Transition;
use crate::config::ServiceConfig;

/// Peers per service besides the actors: the service, a learner, an evaluator, and
/// spares for restarting processes whose dead nodes are not cleaned up yet.
pub(super) const SPARE: usize = 6;

/// The iceoryx2 services of one replay.
pub(super) struct Services {
    pub node: Node<Svc>,
    /// Actors -> service: hellos and flushes, read whatever the rate limiter says.
    pub control: PubSub<Svc, ChunkHeader, ()>,
    /// Service -> actors: answers to hellos and flushes (lossy; actors repeat).
    pub acks: PubSub<Svc, Ack, ()>,
    /// Learner -> service: sample requests and hellos.
    pub requests: PubSub<Svc, RequestMsg, ()>,
    /// Learner -> service: new priorities.
    pub updates: PubSub<Svc, [PriorityUpdate], ()>,
    /// Service -> learner: one batch per request.
    pub batches: PubSub<Svc, [BatchItem], BatchHeader>,
    /// Actors and learner -> service: "something was sent to you".
    pub replay_wake: Wake,
    /// Service -> learner: "a batch was sent".
    pub learner_wake: Wake,
    pub config: ServiceConfig,
    last_cleanup: std::cell::Cell<Instant>,
}

fn name(config: &ServiceConfig, topic: &str) -> anyhow::Result<ServiceName> {
    let full = format!("{}/{topic}", config.name);
    ServiceName::new(&full)
        .map_err(|e| anyhow::anyhow!("bad iceoryx2 service name {full:?}: {e:?}"))
}

/// Peer and queue limits of one service.
pub(super) struct Limits {
    /// Lossy: a full subscriber queue drops its oldest sample instead of blocking.
    pub safe_overflow: bool,
    pub publishers: usize,
    pub subscribers: usize,
    /// Samples a subscriber queues.
    pub buffer: usize,
    /// Samples a late subscriber gets at once.
    pub history: usize,
}

impl Limits {
    pub fn lossless(publishers: usize, subscribers: usize, buffer: usize) -> Self {
        Self {
            safe_overflow: false,
            publishers,
            subscribers,
            buffer,
            history: 0,
        }
    }
}

/// Opens or creates the service `topic` of `config` with `limits` (room for every
/// actor's node); `open` is the builder's `open_or_create`, which iceoryx2 defines
/// apart for slices.
pub(super) fn open_topic<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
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
        // Each actor and the learner open two nodes (the replay's services, the weights).
        .max_nodes(2 * (config.max_actors + SPARE))
        .history_size(limits.history)
        .subscriber_max_buffer_size(limits.buffer)
        .subscriber_max_borrowed_samples(2);
    open(builder).with_context(|| {
        format!(
            "cannot open iceoryx2 service {}/{topic} (a replay with other limits may be using this name; pick another service.name)",
            config.name
        )
    })
}

/// An iceoryx2 event that wakes a receiver after a send to it. Best effort: a
/// notification that cannot be made only delays the receiver until its own timeout
/// (the replay's upkeep period, the learner's 20 ms).
pub(super) struct Wake {
    event: Event<Svc>,
    /// Our notifier, made on the first notify (`None` inside: none could be made).
    notifier: std::cell::OnceCell<Option<Notifier<Svc>>>,
    name: String,
}

impl Wake {
    /// Opens or creates the event `topic` of `config`, with room for a notifier on
    /// every node of every actor.
    fn open(node: &Node<Svc>, config: &ServiceConfig, topic: &str) -> anyhow::Result<Self> {
        let nodes = 2 * (config.max_actors + SPARE);
        let name = format!("{}/{topic}", config.name);
        let event = node
            .service_builder(&self::name(config, topic)?)
            .event()
            .max_nodes(nodes)
            .max_notifiers(nodes)
            .max_listeners(SPARE)
            .open_or_create()
            .with_context(|| {
                format!(
                    "cannot open iceoryx2 event {name} (a replay with other limits may be using this name; pick another service.name)"
                )
            })?;
        Ok(Self {
            event,
            notifier: std::cell::OnceCell::new(),
            name,
        })
    }

    /// The receiver's end.
    pub fn listener(&self) -> anyhow::Result<Listener<Svc>> {
        self.event.listener_builder().create().map_err(|e| {
            anyhow::anyhow!(
                "cannot listen on {}: {e:?} (are other replays or learners using this service.name?)",
                self.name
            )
        })
    }

    /// Wakes every listener.
    pub fn notify(&self) {
        let notifier = self.notifier.get_or_init(|| {
            let made = self.event.notifier_builder().create();
            if let Err(e) = &made {
                eprintln!(
                    "cannot notify {} ({e:?}); its receiver will see this process's sends late",
                    self.name
                );
            }
            made.ok()
        });
        if let Some(notifier) = notifier {
            let _ = notifier.notify();
        }
    }
}

/// Whether anyone subscribes to `service`.
pub(super) fn has_subscribers<P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
    service: &PubSub<Svc, P, H>,
) -> bool {
    service.dynamic_config().number_of_subscribers() > 0
}

/// Sends a sample of no items with `header`; the outer error is the failed loan.
pub(super) fn send_header_only<P: Debug + ZeroCopySend, H: Debug + Default + ZeroCopySend>(
    publisher: &Publisher<Svc, [P], H>,
    header: H,
) -> Result<Result<usize, SendError>, LoanError> {
    let mut sample = publisher.loan_slice_uninit(0)?;
    *sample.user_header_mut() = header;
    // SAFETY: a slice of length 0 has nothing to initialise.
    Ok(unsafe { sample.assume_init() }.send())
}

/// Calls `send` every 20 ms until `answered` returns an answer or `timeout` passes.
pub(super) fn resend_until_answered<T>(
    timeout: Duration,
    mut send: impl FnMut() -> anyhow::Result<()>,
    mut answered: impl FnMut() -> anyhow::Result<Option<T>>,
) -> anyhow::Result<Option<T>> {
    let deadline = Instant::now() + timeout;
    let mut next_send = Instant::now();
    poll_until(deadline, || {
        if Instant::now() >= next_send {
            send()?;
            next_send = Instant::now() + Duration::from_millis(20);
        }
        answered()
    })
}

/// A node of `config`'s namespace, with the dead nodes there cleaned up.
pub(super) fn open_node(config: &ServiceConfig) -> anyhow::Result<Node<Svc>> {
    // iceoryx2 warns at every process start that it uses its default config; errors
    // still show, and IOX2_LOG_LEVEL overrides.
    static QUIET: std::sync::Once = std::sync::Once::new();
    QUIET.call_once(|| set_log_level_from_env_or(LogLevel::Error));
    let node = NodeBuilder::new()
        .config(&IpcNamespace::of(config).iceoryx2_config()?)
        // Signals are the process's business (see `crate::Shutdown`): iceoryx2's own
        // handling swallows SIGTERM after the first wait.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .context("cannot create an iceoryx2 node (is /dev/shm writable?)")?;
    // What iceoryx2 did on creation: a restarted peer finds the old one's slots free.
    super::dead_nodes::cleanup_dead_nodes(&node, node.config().global.creation_timeout);
    Ok(node)
}

impl Services {
    pub fn open(config: &ServiceConfig) -> anyhow::Result<Self> {
        let node = open_node(config)?;
        let actors = config.max_actors + SPARE;
        let lossy = |publishers, subscribers, buffer| Limits {
            safe_overflow: true,
            ..Limits::lossless(publishers, subscribers, buffer)
        };
        Ok(Self {
            control: open_topic::<ChunkHeader, ()>(
                &node,
                config,
                "control",
                lossy(actors, SPARE, 64),
                |b| b.open_or_create(),
            )?,
            acks: open_topic::<Ack, ()>(&node, config, "acks", lossy(SPARE, actors, 16), |b| {
                b.open_or_create()
            })?,
            requests: open_topic::<RequestMsg, ()>(
                &node,
                config,
                "requests",
                Limits::lossless(SPARE, SPARE, 16),
                |b| b.open_or_create(),
            )?,
            updates: open_topic::<[PriorityUpdate], ()>(
                &node,
                config,
                "updates",
                Limits::lossless(SPARE, SPARE, 16),
                |b| b.open_or_create(),
            )?,
            batches: open_topic::<[BatchItem], BatchHeader>(
                &node,
                config,
                "batches",
                Limits::lossless(SPARE, SPARE, 4),
                |b| b.open_or_create(),
            )?,
            replay_wake: Wake::open(&node, config, "wake/replay")?,
            learner_wake: Wake::open(&node, config, "wake/learner")?,
            node,
            config: config.clone(),
            last_cleanup: std::cell::Cell::new(Instant::now()),
        })
    }

    /// Sets up a publisher with one loan that waits up to `send_retry_ms` on a full
    /// receiver, then does `then`, so the caller can check whether the receiver is still
    /// alive.
    pub fn give_up_after<'f, P: Debug + IceoryxSend + ?Sized, H: Debug + ZeroCopySend>(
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
                    // A sender held back (the rate limiter) must wait, not spin: on a
                    // small machine a spinning actor takes the learner's core.
                    std::thread::sleep(Duration::from_micros(200));
                    BackpressureAction::Retry
                } else {
                    then
                }
            })
    }

    /// The transitions service of one actor connection (`sender`): one per actor, so
    /// the replay can take from each in turn (iceoryx2 hands out the samples of one
    /// service in connection order, which would let the first actor starve the others
    /// while the rate limiter holds inserts back). Lossless: a slow replay makes the
    /// actor wait.
    pub fn transitions(
        &self,
        sender: u64,
    ) -> anyhow::Result<PubSub<Svc, [Transition], ChunkHeader>> {
        open_topic::<[Transition], ChunkHeader>(
            &self.node,
            &self.config,
            &format!("transitions/{sender:016x}"),
            Limits::lossless(SPARE, SPARE, self.config.actor_queue),
            |b| b.open_or_create(),
        )
    }

    pub fn cleanup_dead_nodes(&self) {
        super::dead_nodes::cleanup_dead_nodes(&self.node, Duration::ZERO);
        self.last_cleanup.set(Instant::now());
    }

    /// [`Services::cleanup_dead_nodes`] unless that was done within 100 ms (a sender
    /// held back retries every `send_retry_ms`; the scan of /dev/shm costs more).
    pub fn cleanup_dead_nodes_now_and_then(&self) {
        if self.last_cleanup.get().elapsed() >= Duration::from_millis(100) {
            self.cleanup_dead_nodes();
        }
    }
}

/// A token no other sink, learner or replay uses.
pub(super) fn token() -> u64 {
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

/// Sends one sample built by `send` to the replay service and wakes it; on a full
/// receiver that does not drain (or a dead one), cleans dead nodes and retries while
/// `alive()` says the receiver exists. Returns false when no receiver is left.
pub(super) fn deliver(
    services: &Services,
    alive: &dyn Fn() -> bool,
    mut send: impl FnMut() -> Result<usize, SendError>,
) -> anyhow::Result<bool> {
    loop {
        match send() {
            Ok(n) if n > 0 => {
                services.replay_wake.notify();
                return Ok(true);
            }
            Ok(_) | Err(SendError::UnableToDeliver) => {
                services.cleanup_dead_nodes_now_and_then();
                if !alive() {
                    return Ok(false);
                }
            }
            Err(e) => return Err(anyhow::anyhow!("iceoryx2 send failed: {e:?}")),
        }
    }
}

/// Sleeps on `wake` for up to `timeout`, returning at its first notification;
/// returns whether one came.
///
/// Trap: iceoryx2 waits with `SO_RCVTIMEO` in whole microseconds, and a timeout of 0
/// means forever; a timeout under 1 ms only takes what is pending. A listener that
/// fails sleeps instead of spinning.
pub(super) fn nap(wake: &Listener<Svc>, timeout: Duration) -> bool {
    let mut notified = false;
    let result = if timeout < Duration::from_millis(1) {
        wake.try_wait(|_| notified = true)
    } else {
        wake.timed_wait(|_| notified = true, timeout)
    };
    if result.is_err() {
        std::thread::sleep(timeout.min(Duration::from_millis(2)));
    }
    notified
}

/// Polls `ready` every 20 us-1 ms until it returns `Some` or `deadline` passes.
pub(super) fn poll_until<T>(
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
