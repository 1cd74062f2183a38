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
    // min size 10, one sampled transition per insert, drift up to 8.
    let config = ReplayConfig::from_toml_str(
        "[rate_limiter]\nmin_size = 10\nsamples_per_insert = 1.0\ntolerance = 8.0\n\
         [service]\nsnapshot_path = \"\"\nmax_batch = 8\n",
    )
    .unwrap();
    let (mut server, mut connector) = in_process::channel(1);
    let shutdown = Shutdown::new();
    let service = {
        let (config, shutdown) = (config.clone(), shutdown.clone());
        std::thread::spawn(move || {
            ReplayService::new(&config)
                .run(&mut server, &shutdown)
                .unwrap()
        })
    };
    let mut learner = connector.learner().unwrap();
    let short = Duration::from_millis(150);

    // Below the minimum size the learner waits and times out.
    assert!(learner.sample(4, short).unwrap().is_none());
    let mut sink = connector.sink();
    sink.send(&(0..10).map(|s| transition(0, s)).collect::<Vec<_>>())
        .unwrap();
    // The pending request is answered once the size is reached.
    assert_eq!(
        learner
            .sample(4, Duration::from_secs(5))
            .unwrap()
            .unwrap()
            .len(),
        4
    );
    // Debt -4: one more batch of 4 may run ahead (to -8), then sampling waits.
    assert!(learner.sample(4, Duration::from_secs(5)).unwrap().is_some());
    assert!(
        learner.sample(4, short).unwrap().is_none(),
        "sampling must wait at debt -8"
    );

    // The actor may now insert until the debt reaches +8; on the way (after 4
    // inserts) the held request is answered: 4 + 16 = 20 inserts, then it waits.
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
    std::thread::sleep(Duration::from_millis(300));
    let blocked_at = sent.load(Ordering::SeqCst);
    // 20 inserted + at most 1 queued in the channel (capacity 1).
    assert!(
        (20..=21).contains(&blocked_at),
        "actor sent {blocked_at} before blocking"
    );
    // The request that timed out above was answered meanwhile; collect it.
    assert!(learner.sample(4, Duration::from_secs(5)).unwrap().is_some());
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        sent.load(Ordering::SeqCst),
        blocked_at,
        "collecting an answer releases nothing"
    );
    // Each further batch of 4 lets exactly 4 more in.
    let mut expected = blocked_at;
    while expected < 30 {
        assert!(learner.sample(4, Duration::from_secs(5)).unwrap().is_some());
        expected = (expected + 4).min(30);
        let deadline = Instant::now() + Duration::from_secs(5);
        while sent.load(Ordering::SeqCst) < expected {
            assert!(
                Instant::now() < deadline,
                "a sampled batch did not release the actor"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(
            sent.load(Ordering::SeqCst),
            expected,
            "one batch released more than 4 inserts"
        );
    }
    actor.join().unwrap();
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
    let timeout = Duration::from_secs(10);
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
    for a in actors {
        a.join().unwrap();
    }
    std::thread::sleep(Duration::from_millis(100));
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
