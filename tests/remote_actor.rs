//! Remote actors over Zenoh with real processes: a head (`unload train --zenoh-listen`:
//! replay, learner, one local actor, the bridge) and a remote `unload actor
//! --zenoh-connect` that cannot use shared memory (its own mount namespace with an
//! empty /dev/shm) and, where `ip netns` works, its own network namespace joined to
//! the head by a veth pair. Hostile peers are real Zenoh sessions sending bad
//! messages. Counters are polled with deadlines. The tests run one at a time.

use std::sync::Mutex;
use std::time::Duration;
use unload_launcher::supervisor::RoleKind;
use unload_launcher::training_config::TrainConfig;
use unload_launcher::zenoh_link::CertRole;
use unload_remote::wire::{
    ActorMessage, Chunk, Hello, Refusal, WIRE_VERSION, WeightsRequest, run_fingerprint,
};
use unload_replay::{OBS_BYTES, Transition, WorkspaceMask};

mod common;
use common::remote;

use remote::*;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

#[test]
fn a_remote_actor_trains_beside_a_local_one_and_rejoins_after_kill_9() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let netns = Netns::create();
    let (dir, head_host, port, mut head) = run_head("trains", netns.as_ref(), &[]);
    let mut remote = start_remote(&dir, netns.as_ref(), head_host, port, 100);
    let inserts = |actor: u32| {
        labelled(
            &dir,
            "replay",
            &format!("replay_actor_inserts_total{{actor=\"{actor}\"}}"),
        )
    };
    wait_for(
        Duration::from_secs(240),
        "inserts from actor 0 and remote actor 100",
        &dir,
        || (inserts(0)? >= 40.0 && inserts(100)? >= 40.0).then_some(()),
    );
    // The head lists the remote actor's metrics; its weights version advances.
    let first = wait_for(
        Duration::from_secs(120),
        "the remote actor's weights version",
        &dir,
        || metric(&dir, "remote-actor-100", "actor_weights_version").filter(|v| *v > 0.0),
    );
    wait_for(
        Duration::from_secs(240),
        "a newer weights version at the remote actor",
        &dir,
        || metric(&dir, "remote-actor-100", "actor_weights_version").filter(|v| *v > first),
    );

    // kill -9 of the remote actor; a new process with the same id rejoins. (The old
    // process's chunks in flight may still land after the kill: the new process's
    // inserts are counted from its admission.)
    let _ = remote.0.kill();
    let _ = remote.0.wait();
    let episodes = |text: &str| text.matches("episode").count();
    let log_before = episodes(&std::fs::read_to_string(dir.join("remote-100.stderr")).unwrap());
    let _remote = start_remote(&dir, netns.as_ref(), head_host, port, 100);
    wait_for(
        Duration::from_secs(120),
        "the bridge to drop the killed actor and admit the new one",
        &dir,
        || {
            let log = std::fs::read_to_string(dir.join("run/logs/bridge.log")).ok()?;
            let dropped = log.contains("remote actor 100 silent")
                || log.contains("came back as a new process");
            (dropped && log.matches("remote actor 100 joined").count() >= 2).then_some(())
        },
    );
    let before = inserts(100).unwrap();
    wait_for(
        Duration::from_secs(180),
        "inserts from the restarted remote actor",
        &dir,
        || (inserts(100)? > before + 20.0).then_some(()),
    );
    assert!(still_running(&mut head), "the head stopped");
    let log_after = std::fs::read_to_string(dir.join("remote-100.stderr")).unwrap();
    assert!(episodes(&log_after) > log_before);
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("remote-100.json")).unwrap()).unwrap();
    assert!(state["episodes"].as_u64().unwrap() >= 1, "{state}");
    assert_eq!(metric(&dir, "replay", "replay_lost_total"), Some(0.0));
    assert_no_malformed_message(&dir);
}

fn hello_bytes(fingerprint: u64, hello: &Hello) -> Vec<u8> {
    ActorMessage::Hello(hello.clone()).encode(fingerprint)
}

fn chunk_bytes(fingerprint: u64, token: u64, seq: u64, ts: &[Transition], lz4: bool) -> Vec<u8> {
    ActorMessage::Chunk(Chunk::pack(token, seq, ts, lz4)).encode(fingerprint)
}

fn transition(actor_id: u32) -> Transition {
    Transition {
        obs: [7; OBS_BYTES],
        next_obs: [8; OBS_BYTES],
        next_mask: WorkspaceMask([u64::MAX; unload_replay::MASK_WORDS]),
        reward: 0.5,
        discount: 1.0,
        priority: 1.0,
        action: 100,
        step: 0,
        actor_id,
        episode_id: 0,
        weight_version: 0,
    }
}

/// The keys of remote actor 200 (the hostile test's).
const HELLO: &str = "actor/200/hello";
const CHUNK: &str = "actor/200/chunk";

#[test]
fn hostile_peers_are_refused_counted_and_the_head_runs_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // Room in the replay for the head's local actor and one remote actor.
    let (dir, _, port, mut head) = run_head_with("hostile", None, &[], |c| {
        common::few_updates(c);
        c.replay.service.max_actors = 2;
    });
    make_certs(&dir, &["--first-id", "200", "--actors", "2"]);
    let peer = Hostile::connect(&dir, port, CertRole::Actor(200));
    let config = wait_for(Duration::from_secs(120), "the head's config", &dir, || {
        String::from_utf8(peer.ask("config", Vec::new()).ok()?).ok()
    });
    let fingerprint = run_fingerprint(&TrainConfig::from_toml(&config).unwrap());
    let hello = |token: u64| Hello {
        actor_id: 200,
        token,
        next_seq: 0,
        metrics: String::new(),
    };
    let refused = |reason: &str| {
        metric(
            &dir,
            "bridge",
            &format!("bridge_refused_total{{reason=\"{reason}\"}}"),
        )
        .unwrap_or(0.0)
    };

    // A wrong config fingerprint.
    let answer = peer.ask(HELLO, hello_bytes(fingerprint ^ 1, &hello(1)));
    assert_eq!(answer, Err(Some(Refusal::ConfigMismatch)));
    // Another build's wire version (bytes 4..6 of the header).
    let mut other_build = hello_bytes(fingerprint, &hello(1));
    other_build[4..6].copy_from_slice(&(WIRE_VERSION + 1).to_le_bytes());
    assert_eq!(
        peer.ask(HELLO, other_build),
        Err(Some(Refusal::VersionMismatch))
    );
    // A real hello, then the same id from another process.
    let ok = wait_for(
        Duration::from_secs(60),
        "the hello of actor 200",
        &dir,
        || peer.ask(HELLO, hello_bytes(fingerprint, &hello(1))).ok(),
    );
    assert_eq!(ok, 0u64.to_le_bytes());
    assert_eq!(
        peer.ask(HELLO, hello_bytes(fingerprint, &hello(2))),
        Err(Some(Refusal::DuplicateId))
    );
    // A second remote actor finds the head full (a flood of new ids cannot grow it).
    let mut another = hello(4);
    another.actor_id = 201;
    let other = Hostile::connect(&dir, port, CertRole::Actor(201));
    assert_eq!(
        other.ask("actor/201/hello", hello_bytes(fingerprint, &another)),
        Err(Some(Refusal::Full))
    );
    // Under its own key, a hello that names another id: forbidden.
    assert_eq!(
        peer.ask(HELLO, hello_bytes(fingerprint, &another)),
        Err(Some(Refusal::Forbidden))
    );
    // Another actor's key, a local actor's, the learner's: the head's access control
    // drops them before the bridge sees them (no answer at all).
    let quick = Hostile::connect(&dir, port, CertRole::Actor(200)).patience(Duration::from_secs(3));
    let mut local = hello(3);
    local.actor_id = 0;
    for (key, message) in [
        ("actor/201/hello", hello_bytes(fingerprint, &another)),
        ("actor/0/hello", hello_bytes(fingerprint, &local)),
        ("learner/sample", vec![0; 40]),
    ] {
        assert_eq!(quick.ask(key, message), Err(None), "{key}");
    }
    // Truncated, garbage, and invalid chunks.
    let chunk = chunk_bytes(fingerprint, 1, 0, &[transition(200)], true);
    assert_eq!(
        peer.ask(CHUNK, chunk[..chunk.len() - 10].to_vec()),
        Err(Some(Refusal::Malformed))
    );
    assert_eq!(
        peer.ask(CHUNK, chunk[..20].to_vec()),
        Err(Some(Refusal::Malformed))
    );
    assert_eq!(
        peer.ask(CHUNK, vec![0xAB; 5000]),
        Err(Some(Refusal::Malformed))
    );
    // Above the largest valid message: refused by its size, before it is copied.
    for (key, service) in [(HELLO, "hello"), (CHUNK, "chunk"), ("weights", "weights")] {
        let largest = ActorMessage::largest(service).unwrap();
        assert_eq!(
            peer.ask(key, vec![0; largest + 1]),
            Err(Some(Refusal::Malformed)),
            "{service}"
        );
    }
    let mut bad = transition(200);
    bad.reward = f32::NAN;
    assert_eq!(
        peer.ask(CHUNK, chunk_bytes(fingerprint, 1, 0, &[bad], false)),
        Err(Some(Refusal::Malformed))
    );
    let mixed = [transition(200), transition(201)];
    assert_eq!(
        peer.ask(CHUNK, chunk_bytes(fingerprint, 1, 0, &mixed, false)),
        Err(Some(Refusal::Malformed))
    );
    // A chunk after a gap (the ones before it never came): refused, so the actor
    // resends from the gap instead of losing it.
    assert_eq!(
        peer.ask(
            CHUNK,
            chunk_bytes(fingerprint, 1, 1000, &[transition(200)], false)
        ),
        Err(Some(Refusal::OutOfOrder))
    );
    // Another process's token.
    assert_eq!(
        peer.ask(
            CHUNK,
            chunk_bytes(fingerprint, 9, 0, &[transition(200)], false)
        ),
        Err(Some(Refusal::UnknownActor))
    );
    assert_eq!(
        peer.ask("weights", vec![1, 2, 3]),
        Err(Some(Refusal::Malformed))
    );
    let request = ActorMessage::WeightsRequest(WeightsRequest {
        have: u64::MAX,
        fp32: false,
    })
    .encode(fingerprint ^ 1);
    assert_eq!(
        peer.ask("weights", request),
        Err(Some(Refusal::ConfigMismatch))
    );
    // A good chunk still goes in.
    assert_eq!(
        peer.ask(CHUNK, chunk.clone()),
        Ok(1u64.to_le_bytes().to_vec())
    );

    wait_for(
        Duration::from_secs(30),
        "the refusal counters",
        &dir,
        || {
            (refused("config_mismatch") >= 2.0
                && refused("version_mismatch") >= 1.0
                && refused("duplicate_id") >= 1.0
                && refused("malformed") >= 9.0
                && refused("unknown_actor") >= 1.0
                && refused("full") >= 1.0
                && refused("forbidden") >= 1.0)
                .then_some(())
        },
    );
    // Actor 200 goes silent: dropped after remote.actor_timeout_s, its id free again.
    wait_for(
        Duration::from_secs(30),
        "the silent actor dropped",
        &dir,
        || (metric(&dir, "bridge", "bridge_remote_dropped_total")? >= 1.0).then_some(()),
    );
    let again = peer.ask(HELLO, hello_bytes(fingerprint, &hello(2)));
    assert_eq!(again, Ok(0u64.to_le_bytes().to_vec()));
    // Far above the largest chunk: Zenoh's own message limit drops it unread.
    let huge = vec![0; ActorMessage::largest("chunk").unwrap() + (1 << 20)];
    assert_eq!(quick.ask(CHUNK, huge), Err(None));
    let said = [
        "the largest valid one is",
        "is not the head's",
        "is taken by a live remote actor",
        "truncated",
    ];
    assert_ran_on(&mut head, &dir, &said);
}

#[test]
fn a_remote_actor_waits_for_a_head_killed_with_9_and_rejoins_it() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, _, port, mut head) = run_head("head-killed", None, &[]);
    let mut remote = start_remote(&dir, None, "127.0.0.1", port, 100);
    let inserts = || labelled(&dir, "replay", "replay_actor_inserts_total{actor=\"100\"}");
    wait_for(
        Duration::from_secs(240),
        "inserts from remote actor 100",
        &dir,
        || (inserts()? >= 20.0).then_some(()),
    );
    let _ = head.0.kill();
    let _ = head.0.wait();
    wait_for(
        Duration::from_secs(90),
        "every role of the killed head to stop",
        &dir,
        || (!run_processes_alive(&dir)).then_some(()),
    );
    std::fs::remove_file(dir.join("run/prometheus-targets.json")).unwrap();
    let _head = start_head(&dir, "127.0.0.1", port, "100000", &["--resume-if-present"]);
    // The new replay counts from 0: inserts from actor 100 mean it rejoined.
    wait_for(
        Duration::from_secs(180),
        "the remote actor in the restarted head",
        &dir,
        || (inserts()? >= 10.0).then_some(()),
    );
    assert!(
        remote.0.try_wait().unwrap().is_none(),
        "the remote actor exited"
    );
    let log = std::fs::read_to_string(dir.join("remote-100.stderr")).unwrap();
    assert!(log.matches("joined the head").count() >= 2, "{log}");
}

#[test]
fn a_bridge_killed_with_9_is_restarted_and_the_remote_actor_rejoins() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, _, port, mut head) = run_head("bridge-killed", None, &[]);
    let _remote = start_remote(&dir, None, "127.0.0.1", port, 100);
    let inserts = || labelled(&dir, "replay", "replay_actor_inserts_total{actor=\"100\"}");
    let wait = Duration::from_secs(240);
    wait_for(wait, "inserts from remote actor 100", &dir, || {
        (inserts()? >= 20.0).then_some(())
    });
    let bridge = run_pids(&dir, RoleKind::Bridge);
    assert_eq!(bridge.len(), 1, "bridge processes: {bridge:?}");
    let killed = std::process::Command::new("kill")
        .args(["-9", &bridge[0].to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    wait_for(wait, "the launcher to restart the bridge", &dir, || {
        let restarts = labelled(&dir, "launcher", "launcher_restarts_total{role=\"bridge\"}")?;
        (restarts >= 1.0 && run_pids(&dir, RoleKind::Bridge).len() == 1).then_some(())
    });
    let before = inserts().unwrap();
    wait_for(wait, "inserts through the restarted bridge", &dir, || {
        (inserts()? > before + 20.0).then_some(())
    });
    assert!(still_running(&mut head), "the head stopped");
    assert_eq!(metric(&dir, "replay", "replay_lost_total"), Some(0.0));
    let log = std::fs::read_to_string(dir.join("remote-100.stderr")).unwrap();
    assert!(log.matches("joined the head").count() >= 2, "{log}");
}

#[test]
fn a_remote_actor_held_by_the_rate_limiter_stops_within_5_s_of_sigterm() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // 100 updates per env step: the learner samples far slower than the actors step,
    // so past the replay's warm-up the rate limiter holds the inserts back.
    let (dir, head_host, port, _head) = run_head_with("held", None, &[], |c| {
        c.schedule.updates_per_env_step = 100.0;
        c.replay.rate_limiter.samples_per_insert = 100.0 * c.learner.batch_size as f64;
        c.replay.rate_limiter.tolerance = 1000.0;
        // One chunk on its way at a time: the actor waits on each chunk's answer.
        c.remote.chunks_in_flight = 1;
    });
    let mut remote = start_remote(&dir, None, head_host, port, 100);
    wait_for(Duration::from_secs(120), "inserts held", &dir, || {
        let remote_in = labelled(&dir, "replay", "replay_actor_inserts_total{actor=\"100\"}")?;
        let held = labelled(
            &dir,
            "replay",
            "replay_rate_limiter_waits_total{side=\"insert\"}",
        )?;
        (remote_in > 0.0 && held >= 1.0).then_some(())
    });
    let took = stop_within(&mut remote, Duration::from_secs(5));
    assert!(
        took.is_some(),
        "the held remote actor still runs 5 s after SIGTERM"
    );
}
