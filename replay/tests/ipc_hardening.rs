//! Hardening of the iceoryx2 transport, over real shared memory between threads of
//! this process (each test under its own `service.name`, so they run in parallel):
//! batch-size limits, a second replay on one name, the config handshake, control
//! messages while the rate limiter holds inserts, a replay restart under a live actor
//! and learner. Waits poll a condition up to a deadline; no
//! sleep decides an outcome.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use iceoryx2::prelude::*;
use unload_replay::transport::ipc::messages::{
    BatchHeader, BatchItem, RequestMsg, STATUS_TOO_LARGE,
};
use unload_replay::transport::ipc::{
    IpcLearner, IpcNamespace, IpcServer, IpcSink, config_fingerprint,
};
use unload_replay::{
    Batch, LearnerReplayClient, OBS_BYTES, PrioritizedReplay, ReplayConfig, ReplayMetrics,
    ReplayService, Shutdown, Transition, TransitionSink, WorkspaceMask,
};

mod common;
use common::{TIMEOUT, wait_until};

/// How long one `sample_into` waits inside a polling loop.
const POLL: Duration = Duration::from_millis(100);

/// Small limits (max_batch 8, chunks of 4, queues of 4) under a name of this test.
fn config(test: &str, rate_limiter: &str) -> ReplayConfig {
    let name = format!("unload-test/ipc-hardening-{}-{test}", std::process::id());
    ReplayConfig::from_toml_str(&format!(
        "[replay]\ncapacity = 1000\n[rate_limiter]\n{rate_limiter}\n[service]\n\
         name = \"{name}\"\nsnapshot_path = \"\"\nmax_batch = 8\nmax_actors = 4\n\
         actor_chunk = 4\nactor_queue = 4\n"
    ))
    .unwrap()
}

/// Valid transitions whose reward (and obs) tell the step.
fn transitions(steps: std::ops::Range<u16>) -> Vec<Transition> {
    steps
        .map(|step| {
            let mut obs = [0u8; OBS_BYTES];
            obs[..2].copy_from_slice(&step.to_le_bytes());
            Transition {
                obs,
                next_obs: obs,
                next_mask: WorkspaceMask([1; 64]),
                reward: f32::from(step),
                discount: 1.0,
                priority: f32::NAN,
                action: step % 4096,
                step,
                actor_id: 0,
                episode_id: 1,
                weight_version: 0,
            }
        })
        .collect()
}

/// A replay service bound to `config` and run on a thread until [`Served::stop`]
/// (or drop).
struct Served {
    shutdown: Shutdown,
    thread: Option<JoinHandle<PrioritizedReplay>>,
    metrics: ReplayMetrics,
}

impl Served {
    fn start(config: &ReplayConfig) -> Self {
        let mut server = IpcServer::bind(config).unwrap();
        let shutdown = Shutdown::new();
        let metrics = ReplayMetrics::unregistered().unwrap();
        let thread = {
            let (config, shutdown, metrics) = (config.clone(), shutdown.clone(), metrics.clone());
            std::thread::spawn(move || {
                let replay = ReplayService::new(&config)
                    .with_metrics(metrics)
                    .run(&mut server, &shutdown)
                    .expect("the replay service failed");
                // Its ports are gone once `stop` returns.
                drop(server);
                replay
            })
        };
        Self {
            shutdown,
            thread: Some(thread),
            metrics,
        }
    }

    /// Whether the service loop still runs.
    fn running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the service and returns its replay.
    fn stop(mut self) -> PrioritizedReplay {
        self.shutdown.request();
        let thread = self.thread.take().expect("not stopped yet");
        thread.join().expect("the replay service thread panicked")
    }
}

impl Drop for Served {
    fn drop(&mut self) {
        self.shutdown.request();
    }
}

/// Sends a raw `RequestMsg` for `batch_size` (what a learner without its client-side
/// check would send) until it is answered; returns the answer's status.
fn raw_request(config: &ReplayConfig, batch_size: u64) -> u64 {
    let node = NodeBuilder::new()
        .config(&IpcNamespace::of(&config.service).iceoryx2_config().unwrap())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc_threadsafe::Service>()
        .unwrap();
    let topic = |t: &str| ServiceName::new(&format!("{}/{t}", config.service.name)).unwrap();
    let requests = node
        .service_builder(&topic("requests"))
        .publish_subscribe::<RequestMsg>()
        .open()
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let batches = node
        .service_builder(&topic("batches"))
        .publish_subscribe::<[BatchItem]>()
        .user_header::<BatchHeader>()
        .open()
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let msg = RequestMsg {
        id: 0x5eed_0000_0000_0001,
        batch_size,
        config: config_fingerprint(config),
    };
    let mut status = None;
    wait_until("an answer to the raw request", || {
        requests.send_copy(msg).unwrap();
        while let Some(sample) = batches.receive().unwrap() {
            if sample.user_header().request_id == msg.id {
                status = Some(sample.user_header().status);
            }
        }
        status.is_some()
    });
    status.unwrap()
}

#[test]
fn too_large_batches_are_refused_and_the_service_keeps_serving() {
    let config = config("too-large", "min_size = 1\ntolerance = inf");
    let served = Served::start(&config);
    let mut sink = IpcSink::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    sink.send(&transitions(0..8)).unwrap();
    sink.flush(TIMEOUT).unwrap();
    let mut learner = IpcLearner::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    let mut batch = Batch::default();

    // Client side: outside 1..=max_batch (8) is an error before anything is sent.
    for n in [0, 9, 10_000] {
        let err = learner
            .sample_into(n, POLL, &mut batch)
            .expect_err("a batch size outside 1..=8 must be refused")
            .to_string();
        assert!(err.contains("max_batch"), "size {n}: {err}");
    }
    // Server side: a request for 9 is answered TOO_LARGE (not queued, not fatal).
    assert_eq!(raw_request(&config, 9), STATUS_TOO_LARGE);

    // The service still runs and serves the learner, which saw that answer to
    // another client too and must ignore it.
    wait_until("a batch after the refused requests", || {
        learner.sample_into(8, POLL, &mut batch).unwrap()
    });
    assert_eq!(batch.len(), 8);
    assert!(served.running());
    assert_eq!(served.stop().len(), 8);
}

#[test]
fn a_second_replay_on_the_same_name_is_refused() {
    let config = config("second-bind", "min_size = 1\ntolerance = inf");
    let served = Served::start(&config);
    let err = IpcServer::bind(&config)
        .err()
        .expect("a second replay on one name must be refused")
        .to_string();
    assert!(err.contains("another replay service"), "{err}");

    // The first one still serves.
    let mut sink = IpcSink::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    sink.send(&transitions(0..4)).unwrap();
    sink.flush(TIMEOUT).unwrap();
    assert_eq!(served.stop().len(), 4);
}

#[test]
fn peers_with_another_config_are_refused_at_the_handshake() {
    let config = config("fingerprint", "min_size = 1\ntolerance = inf");
    let served = Served::start(&config);
    let mut sink = IpcSink::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    sink.send(&transitions(0..8)).unwrap();
    sink.flush(TIMEOUT).unwrap();
    let mut learner = IpcLearner::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    let mut batch = Batch::default();
    wait_until("a first batch", || {
        learner.sample_into(8, POLL, &mut batch).unwrap()
    });

    // What the replay and its peers must agree on.
    let mut other_ratio = config.clone();
    other_ratio.rate_limiter.samples_per_insert = 2.0;
    let mut other_capacity = config.clone();
    other_capacity.replay.capacity += 1;
    let short = Duration::from_secs(3);
    for other in [&other_ratio, &other_capacity] {
        other.validate().unwrap();
        let sink = IpcSink::connect(other, Shutdown::new(), short).err();
        let learner = IpcLearner::connect(other, Shutdown::new(), short).err();
        for (who, err) in [("actor", sink), ("learner", learner)] {
            let err = err
                .unwrap_or_else(|| panic!("an {who} with another config was accepted"))
                .to_string();
            assert!(err.contains("refused") && err.contains("config"), "{err}");
        }
    }

    // Paths and timings are the peer's own business.
    let mut relaxed = config.clone();
    relaxed.service.snapshot_path = "elsewhere/replay.snapshot".into();
    relaxed.service.send_retry_ms += 7;
    let mut sink = IpcSink::connect(&relaxed, Shutdown::new(), TIMEOUT).unwrap();
    sink.send(&transitions(8..12)).unwrap();
    sink.flush(TIMEOUT).unwrap();
    let mut relaxed_learner = IpcLearner::connect(&relaxed, Shutdown::new(), TIMEOUT).unwrap();
    wait_until("a batch for the relaxed learner", || {
        relaxed_learner.sample_into(8, POLL, &mut batch).unwrap()
    });

    // The refusals were answered on the learners' shared topic: the first learner,
    // which saw them all, still works.
    wait_until("a batch for the first learner", || {
        learner.sample_into(8, POLL, &mut batch).unwrap()
    });
    assert_eq!(served.stop().len(), 12);
}

#[test]
fn control_messages_pass_while_the_rate_limiter_holds_inserts() {
    // One sampled transition per insert, the smallest valid tolerance: after two
    // chunks (8 inserts) inserts wait for a learner that never comes.
    let config = config(
        "control",
        "min_size = 1\nsamples_per_insert = 1.0\ntolerance = 4.5",
    );
    let served = Served::start(&config);
    let stop_actor = Shutdown::new();
    let mut sink = IpcSink::connect(&config, stop_actor.clone(), TIMEOUT).unwrap();
    let chunks_sent = Arc::new(AtomicUsize::new(0));
    let actor = {
        let chunks_sent = chunks_sent.clone();
        std::thread::spawn(move || -> anyhow::Result<()> {
            for c in 0..40 {
                sink.send(&transitions(c * 4..c * 4 + 4))?;
                chunks_sent.fetch_add(1, Ordering::SeqCst);
            }
            Ok(())
        })
    };
    // Two chunks inserted and a full queue: only then can the actor have sent this
    // many, and its next send blocks.
    let full = 2 + config.service.actor_queue;
    wait_until("the actor to fill its queue", || {
        chunks_sent.load(Ordering::SeqCst) >= full
    });

    // A new actor and a learner still get their hellos answered.
    let short = Duration::from_secs(3);
    let mut newcomer = IpcSink::connect(&config, Shutdown::new(), short)
        .expect("a hello must be answered while inserts are held");
    newcomer.flush(short).unwrap();
    IpcLearner::connect(&config, Shutdown::new(), short).unwrap();
    assert!(!actor.is_finished(), "the actor was not held back");

    // A stop request frees the blocked actor; every chunk it sent is kept.
    stop_actor.request();
    let err = actor
        .join()
        .unwrap()
        .expect_err("the actor cannot have sent all");
    assert!(err.to_string().contains("stopped"), "{err}");
    let sent = chunks_sent.load(Ordering::SeqCst);
    assert_eq!(served.stop().len(), 4 * sent);
}

#[test]
fn actor_and_learner_survive_a_replay_restart() {
    let config = config(
        "restart",
        "min_size = 1\nsamples_per_insert = 1.0\ntolerance = 4.5",
    );
    let first = Served::start(&config);
    let mut sink = IpcSink::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    sink.send(&transitions(0..8)).unwrap();
    sink.flush(TIMEOUT).unwrap();
    let mut learner = IpcLearner::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    let mut batch = Batch::default();
    // 8 inserts allow two batches of 4 (the second one prefetched); the limiter holds
    // the third request, which dies with this replay.
    for _ in 0..2 {
        wait_until("a batch from the first replay", || {
            learner.sample_into(4, POLL, &mut batch).unwrap()
        });
    }
    assert!(!learner.sample_into(4, POLL, &mut batch).unwrap());
    assert_eq!(first.stop().len(), 8);

    // The new replay binds once the actor has found the old one gone.
    let restart = {
        let (config, waits) = (config.clone(), sink.replay_waits());
        std::thread::spawn(move || {
            wait_until("the actor waiting for the replay", || {
                waits.load(Ordering::SeqCst) >= 1
            });
            Served::start(&config)
        })
    };
    sink.send(&transitions(100..108)).unwrap();
    assert!(
        sink.reconnects() >= 1,
        "the actor did not wait for the replay"
    );
    let second = restart.join().unwrap();
    // The new replay confirms what was sent to it (counting from the actor's
    // sequence number, not from 0).
    sink.flush(TIMEOUT).unwrap();

    // The learner asks the new replay again and gets its transitions.
    wait_until("a batch from the restarted replay", || {
        learner.sample_into(4, POLL, &mut batch).unwrap()
    });
    assert!(learner.reconnects() >= 1);
    assert!(
        batch.rewards.iter().all(|&r| r >= 100.0),
        "{:?}",
        batch.rewards
    );
    assert_eq!(second.stop().len(), 8);
}

#[test]
fn a_replay_whose_upkeep_is_a_minute_away_is_woken_by_every_send() {
    // Between turns the replay sleeps until its next upkeep unless a peer's send wakes
    // it: with upkeep a minute away, every answer below comes from a wake-up.
    let mut config = config("woken", "min_size = 1");
    config.service.dead_node_check_ms = 60_000;
    let served = Served::start(&config);
    let mut sink = IpcSink::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    let mut learner = IpcLearner::connect(&config, Shutdown::new(), TIMEOUT).unwrap();
    for round in 0..5u16 {
        sink.send(&transitions(round * 4..round * 4 + 4)).unwrap();
        sink.flush(TIMEOUT).unwrap();
        let batch = learner
            .sample(4, TIMEOUT)
            .unwrap()
            .expect("a batch within the timeout");
        learner.update_priorities(&batch.keys, &[1.0; 4]).unwrap();
    }
    // Each round's chunk, request and priorities came while the replay slept; the
    // 100 ms cap on a sleep would also answer them, so count what ended the sleeps.
    let sleeps = served.metrics.sleeps.clone();
    let replay = served.stop();
    assert_eq!(replay.counters().inserts, 20);
    let woken = sleeps.with_label_values(&["wake"]).get();
    assert!(
        woken >= 5,
        "only {woken} sleeps ended by a wake-up in 5 rounds"
    );
}
