//! The service loop over both transports: rate limiting as specified, and an
//! iceoryx2 round trip (threads here; processes in the root crate's tests).

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use unload_replay::transport::in_process;
use unload_replay::transport::ipc::{IpcLearner, IpcServer, IpcSink};
use unload_replay::{
    LearnerReplayClient, OBS_BYTES, ReplayConfig, ReplayService, Shutdown, Transition,
    TransitionSink, WorkspaceMask,
};

mod common;
use common::wait_until;

fn transition(actor: u32, step: u16) -> Transition {
    let mut obs = [0u8; OBS_BYTES];
    obs[..4].copy_from_slice(&actor.to_le_bytes());
    obs[4..6].copy_from_slice(&step.to_le_bytes());
    let mut next_obs = obs;
    next_obs[4..6].copy_from_slice(&(step + 1).to_le_bytes());
    Transition {
        obs,
        next_obs,
        next_mask: WorkspaceMask([1; 64]),
        reward: f32::from(step),
        discount: 1.0,
        priority: f32::NAN,
        action: step,
        step,
        actor_id: actor,
        episode_id: 7,
        weight_version: 0,
    }
}

fn config(extra: &str) -> ReplayConfig {
    ReplayConfig::from_toml_str(&format!(
        "[service]\nsnapshot_path = \"\"\nmax_batch = 8\nmax_actors = 4\nactor_chunk = 4\nactor_queue = 4\n{extra}"
    ))
    .unwrap()
}

#[test]
fn rate_limiter_blocks_and_releases_both_sides() {
    // min size 10, one sampled transition per insert, drift up to 8; metrics reported
    // every millisecond so the test can watch the service's own counters.
    let config = ReplayConfig::from_toml_str(
        "[rate_limiter]\nmin_size = 10\nsamples_per_insert = 1.0\ntolerance = 8.0\n\
         [service]\nsnapshot_path = \"\"\nmax_batch = 8\ndead_node_check_ms = 1\n",
    )
    .unwrap();
    let metrics = unload_replay::ReplayMetrics::unregistered().unwrap();
    let inserts = metrics.inserts.clone();
    let insert_waits = metrics.rate_limiter_waits.with_label_values(&["insert"]);
    let sample_waits = metrics.rate_limiter_waits.with_label_values(&["sample"]);
    let timed_out_sleeps = metrics.sleeps.with_label_values(&["timeout"]);
    let (mut server, mut connector) = in_process::channel(1);
    let shutdown = Shutdown::new();
    let service = {
        let (config, shutdown) = (config.clone(), shutdown.clone());
        std::thread::spawn(move || {
            ReplayService::new(&config)
                .with_metrics(metrics)
                .run(&mut server, &shutdown)
                .unwrap()
        })
    };
    let mut learner = connector.learner().unwrap();
    let short = Duration::from_millis(50);

    // Below the minimum size the learner's request waits (the service says so).
    assert!(learner.sample(4, short).unwrap().is_none());
    wait_until("sampling waits below min_size", || sample_waits.get() >= 1);
    let mut sink = connector.sink();
    sink.send(&(0..10).map(|s| transition(0, s)).collect::<Vec<_>>())
        .unwrap();
    // The pending request is answered once the size is reached.
    let first = learner.sample(4, Duration::from_secs(5)).unwrap().unwrap();
    assert_eq!(first.len(), 4);
    // Debt -4: one more batch of 4 may run ahead (to -8), then sampling waits.
    assert!(learner.sample(4, Duration::from_secs(5)).unwrap().is_some());
    let waits = sample_waits.get();
    assert!(learner.sample(4, short).unwrap().is_none());
    wait_until("sampling waits at debt -8", || sample_waits.get() > waits);

    // The actor may now insert until the debt reaches +8; on the way (after 4
    // inserts) the held request is answered: 10 + 4 + 16 = 30 inserts, then inserts
    // wait, with the actor's next chunk queued in the channel.
    assert_eq!(insert_waits.get(), 0);
    let sent = Arc::new(AtomicUsize::new(0));
    let actor = {
        let sent = sent.clone();
        std::thread::spawn(move || {
            for s in 10..40 {
                sink.send(&[transition(0, s)]).unwrap();
                sent.fetch_add(1, Ordering::SeqCst);
            }
        })
    };
    // The service counts a wait when the limiter holds inserts back. A sleep that
    // times out ends at the next upkeep, which reports the insert counter: two of them
    // after the wait, it holds every insert the limiter let in, extra ones included.
    let blocked = |expected: u64, waits: u64| {
        wait_until(&format!("inserts wait near {expected}"), || {
            insert_waits.get() > waits
        });
        let sleeps = timed_out_sleeps.get();
        wait_until("two upkeeps after the wait", || {
            timed_out_sleeps.get() >= sleeps + 2
        });
        assert_eq!(
            inserts.get(),
            expected,
            "the limiter let the wrong number in"
        );
    };
    blocked(30, 0);
    // The request that timed out above was answered meanwhile; collecting it
    // releases nothing.
    assert!(learner.sample(4, Duration::from_secs(5)).unwrap().is_some());
    assert_eq!(inserts.get(), 30);
    // Each further batch of 4 lets exactly 4 more in.
    for expected in [34, 38, 40] {
        let waits = insert_waits.get();
        assert!(learner.sample(4, Duration::from_secs(5)).unwrap().is_some());
        if expected < 40 {
            blocked(expected, waits);
        } else {
            wait_until("the last inserts", || inserts.get() == 40);
        }
    }
    actor.join().unwrap();
    assert_eq!(sent.load(Ordering::SeqCst), 30);
    shutdown.request();
    let replay = service.join().unwrap();
    assert_eq!(replay.len(), 40);
}

#[test]
fn ipc_round_trip_between_threads() {
    let name = format!("unload-test/replay-{}-{}", std::process::id(), line!());
    let config = config(&format!(
        "name = \"{name}\"\n[rate_limiter]\nmin_size = 1\ntolerance = inf\n"
    ));
    let shutdown = Shutdown::new();
    let mut server = IpcServer::bind(&config).unwrap();
    let service = {
        let (config, shutdown) = (config.clone(), shutdown.clone());
        std::thread::spawn(move || {
            let replay = ReplayService::new(&config)
                .run(&mut server, &shutdown)
                .unwrap();
            (replay, server)
        })
    };
    // A deadline against a hang, not a throughput budget (`unload bench replay` times it).
    let timeout = Duration::from_secs(120);
    let actors: Vec<_> = (0..2u32)
        .map(|actor| {
            let config = config.clone();
            std::thread::spawn(move || {
                let mut sink = IpcSink::connect(&config, Shutdown::new(), timeout).unwrap();
                for s in (0..300u16).step_by(3) {
                    let chunk: Vec<_> = (s..s + 3).map(|s| transition(actor, s)).collect();
                    sink.send(&chunk).unwrap();
                }
                sink.flush(timeout).unwrap();
            })
        })
        .collect();
    let mut learner = IpcLearner::connect(&config, Shutdown::new(), timeout).unwrap();
    let start = Instant::now();
    let mut batch = Default::default();
    let mut got = 0;
    while got < 50 {
        assert!(start.elapsed() < timeout, "learner got only {got} batches");
        if learner
            .sample_into(8, Duration::from_secs(1), &mut batch)
            .unwrap()
        {
            let b: &unload_replay::Batch = &batch;
            assert_eq!(b.len(), 8);
            for i in 0..8 {
                // obs encodes the step, reward is the step.
                let step = u16::from_le_bytes([b.obs[i * OBS_BYTES + 4], b.obs[i * OBS_BYTES + 5]]);
                assert_eq!(b.rewards[i], f32::from(step));
            }
            learner.update_priorities(&b.keys, &[0.5; 8]).unwrap();
            got += 1;
        }
    }
    // Each actor's flush returned once the replay held its chunks.
    for a in actors {
        a.join().unwrap();
    }
    shutdown.request();
    let (replay, server) = service.join().unwrap();
    use unload_replay::ServerTransport;
    assert_eq!(server.lost(), 0);
    assert_eq!(replay.len(), 600);
    assert!(replay.counters().updates > 0);
    for actor in 0..2 {
        let mut steps: Vec<u16> = replay
            .keys()
            .map(|k| replay.get(k).unwrap())
            .filter(|t| t.actor_id == actor)
            .map(|t| t.step)
            .collect();
        steps.sort();
        assert_eq!(steps, (0..300).collect::<Vec<_>>());
    }
}
