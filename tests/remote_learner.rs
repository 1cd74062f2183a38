//! A remote learner over Zenoh with real processes: a head (`unload train
//! --zenoh-listen --remote-learner`: replay, one local actor, the bridge, no learner)
//! and `unload learner --zenoh-connect` that cannot use shared memory (its own mount
//! namespace with an empty /dev/shm) and, where `ip netns` works, its own network
//! namespace joined to the head by a veth pair; a hostile Zenoh client speaking the
//! learner's messages by hand. Counters are polled with deadlines. The tests run one
//! at a time.

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

mod common;
use common::remote;

use remote::{
    Hostile, Netns, Proc, assert_no_malformed_message, assert_ran_on, isolated, labelled, metric,
    remote_host, run_head_with, run_pids, still_running, stop_within, wait_for,
};
use unload_launcher::supervisor::{RoleKind, metric_sum, metrics_address};
use unload_launcher::training_config::TrainConfig;
use unload_launcher::zenoh_link::CertRole;
use unload_learner::Learner;
use unload_remote::wire::{LearnerMessage, LearnerRequest, Refusal, SampleAsk, run_fingerprint};
use unload_replay::SampleKey;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// `unload learner --zenoh-connect` with its own `--out` (resumed when present).
fn start_learner(dir: &Path, netns: Option<&Netns>, head: &str, port: u16) -> Proc {
    let args = format!(
        "learner --zenoh-connect quic/{head}:{port} --tls {} --out {} --resume-if-present --metrics-addr {}:0 --wait-s 90",
        dir.join("tls").display(),
        dir.join("learner").display(),
        remote_host(netns)
    );
    isolated(dir, netns, "learner", &args)
}

/// `learner_updates_total` of the newest learner process (its last metrics line).
fn updates(dir: &Path) -> Option<f64> {
    let log = std::fs::read_to_string(dir.join("learner.stderr")).ok()?;
    let addr = log.lines().rev().find_map(metrics_address)?;
    metric_sum(
        &common::http_get(addr, "/metrics").ok()?,
        "learner_updates_total",
    )
}

#[test]
fn a_remote_learner_trains_the_head_and_resumes_after_kill_9() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let netns = Netns::create();
    let (dir, head_host, port, mut head) =
        run_head_with("learner", netns.as_ref(), &["--remote-learner"], |_| {});
    let mut learner = start_learner(&dir, netns.as_ref(), head_host, port);
    let wait = Duration::from_secs(300);
    wait_for(wait, "remote learner updates", &dir, || {
        (updates(&dir)? >= 20.0).then_some(())
    });
    // The head's local actor acts with the remote learner's weights.
    let version = || metric(&dir, "actor-0", "actor_weights_version");
    let first = wait_for(wait, "the local actor's weights version", &dir, || {
        version().filter(|v| *v > 0.0)
    });
    wait_for(
        wait,
        "a newer weights version at the local actor",
        &dir,
        || version().filter(|v| *v > first),
    );
    wait_for(wait, "a checkpoint of the remote learner", &dir, || {
        dir.join("learner/checkpoint").exists().then_some(())
    });

    // kill -9 of the remote learner; a new one resumes from its checkpoint.
    let _ = learner.0.kill();
    let _ = learner.0.wait();
    let before = labelled(&dir, "replay", "replay_actor_inserts_total{actor=\"0\"}").unwrap();
    let _learner = start_learner(&dir, netns.as_ref(), head_host, port);
    let resumed: f64 = wait_for(wait, "the learner resumed", &dir, || {
        let log = std::fs::read_to_string(dir.join("learner.stderr")).ok()?;
        let line = log
            .lines()
            .find(|l| l.starts_with("learner: resumed at "))?;
        line.split(' ').nth(3)?.parse().ok()
    });
    assert!(resumed > 0.0, "resumed at {resumed} updates");
    wait_for(wait, "updates of the resumed learner", &dir, || {
        (updates(&dir)? >= resumed + 10.0).then_some(())
    });
    wait_for(wait, "inserts after the learner's restart", &dir, || {
        let now = labelled(&dir, "replay", "replay_actor_inserts_total{actor=\"0\"}")?;
        (now > before + 10.0).then_some(())
    });
    assert!(still_running(&mut head), "the head stopped");
    assert_eq!(metric(&dir, "replay", "replay_lost_total"), Some(0.0));
    assert_no_malformed_message(&dir);
    let bridge = std::fs::read_to_string(dir.join("run/logs/bridge.log")).unwrap();
    assert!(bridge.contains("remote learner"), "{bridge}");
    let head_log = std::fs::read_to_string(dir.join("head.stderr")).unwrap();
    assert!(!head_log.contains("learner crashed"), "{head_log}");
}

/// The bytes of `message` from learner `token` of a run of fingerprint `fp`.
fn request(fp: u64, token: u64, message: LearnerMessage<'_>) -> Vec<u8> {
    LearnerRequest { token, message }.encode(fp)
}

fn encode_sample(fp: u64, token: u64, ask: SampleAsk) -> Vec<u8> {
    request(fp, token, LearnerMessage::Sample(ask))
}

#[test]
fn hostile_learner_messages_are_refused_counted_and_the_head_runs_on() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, _, port, mut head) =
        run_head_with("learner-hostile", None, &["--remote-learner"], |_| {});
    let peer = Hostile::connect(&dir, port, CertRole::Learner);
    let config = wait_for(Duration::from_secs(120), "the head's config", &dir, || {
        String::from_utf8(peer.ask("config", Vec::new()).ok()?).ok()
    });
    let config = TrainConfig::from_toml(&config).unwrap();
    let fp = run_fingerprint(&config);
    let ask = SampleAsk {
        batch_size: 8,
        wait_ms: 10,
    };
    let refused = |reason: &str| {
        let series = format!("bridge_refused_total{{reason=\"{reason}\"}}");
        metric(&dir, "bridge", &series).unwrap_or(0.0)
    };
    let sample = |bytes: Vec<u8>| peer.ask("learner/sample", bytes);
    let malformed = Err(Some(Refusal::Malformed));

    assert_eq!(
        sample(encode_sample(fp ^ 1, 1, ask)),
        Err(Some(Refusal::ConfigMismatch))
    );
    // Learner 1 takes the slot (no batch yet: the replay is below its minimum).
    wait_for(
        Duration::from_secs(60),
        "learner 1's first sample",
        &dir,
        || sample(encode_sample(fp, 1, ask)).ok(),
    );
    assert_eq!(
        sample(encode_sample(fp, 2, ask)),
        Err(Some(Refusal::LearnerTaken))
    );
    let good = encode_sample(fp, 1, ask);
    assert_eq!(sample(good[..good.len() - 2].to_vec()), malformed);
    assert_eq!(sample(vec![0xAB; 300]), malformed);
    for (batch_size, wait_ms) in [(0, 10), (100_000, 10), (8, 1_000_000)] {
        let bad = SampleAsk {
            batch_size,
            wait_ms,
        };
        assert_eq!(sample(encode_sample(fp, 1, bad)), malformed);
    }
    let key = |slot| SampleKey {
        slot,
        generation: 0,
    };
    let priorities = |keys: &[SampleKey], values: &[f32]| {
        let message = LearnerMessage::Priorities {
            keys: keys.into(),
            priorities: values.into(),
        };
        peer.ask("learner/priorities", request(fp, 1, message))
    };
    assert_eq!(priorities(&[key(0)], &[f32::NAN]), malformed);
    assert_eq!(priorities(&[key(u32::MAX)], &[1.0]), malformed);
    assert_eq!(priorities(&[key(0)], &[1.0]), Ok(Vec::new()));
    // Weights: garbage, another network, a NaN; then good ones.
    let publish = |blob: &[u8]| {
        peer.ask(
            "learner/publish",
            request(fp, 1, LearnerMessage::Publish(blob)),
        )
    };
    assert_eq!(publish(&[1, 2, 3]), malformed);
    let mut other = config.learner.clone();
    other.network.width_divisor *= 2;
    let other = Learner::new(other).unwrap().policy_weights().unwrap();
    assert_eq!(publish(&other.to_bytes_bf16()), malformed);
    let mut weights = Learner::new(config.learner.clone())
        .unwrap()
        .policy_weights()
        .unwrap();
    weights.version = 7;
    let mut nan = weights.clone();
    nan.tensors[0].data[0] = f32::NAN;
    assert_eq!(publish(&nan.to_bytes()), malformed);
    assert_eq!(publish(&weights.to_bytes_bf16()), Ok(Vec::new()));
    assert_eq!(peer.ask("learner/nothing", good.clone()), malformed);
    // The local actor acts with the weights learner 1 published.
    wait_for(
        Duration::from_secs(120),
        "version 7 at the local actor",
        &dir,
        || (metric(&dir, "actor-0", "actor_weights_version")? == 7.0).then_some(()),
    );
    wait_for(
        Duration::from_secs(30),
        "the refusal counters",
        &dir,
        || {
            (refused("config_mismatch") >= 1.0
                && refused("learner_taken") >= 1.0
                && refused("malformed") >= 11.0)
                .then_some(())
        },
    );
    let said = ["another remote learner is connected", "non-finite"];
    assert_ran_on(&mut head, &dir, &said);
}

#[test]
fn a_remote_learner_waiting_on_a_silent_head_stops_within_5_s_of_sigterm() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, head_host, port, _head) =
        run_head_with("learner-silent", None, &["--remote-learner"], |_| {});
    let mut learner = start_learner(&dir, None, head_host, port);
    wait_for(
        Duration::from_secs(120),
        "the learner's first update",
        &dir,
        || (updates(&dir)? >= 1.0).then_some(()),
    );
    // The bridge stops answering (SIGSTOP): the learner's requests wait for
    // remote.request_timeout_s (20 s) each, then it retries.
    let bridge = run_pids(&dir, RoleKind::Bridge);
    assert_eq!(bridge.len(), 1);
    let signal = |sig: &str| {
        let pid = bridge[0].to_string();
        assert!(
            Command::new("kill")
                .args([sig, &pid])
                .status()
                .unwrap()
                .success()
        );
    };
    signal("-STOP");
    let took = stop_within(&mut learner, Duration::from_secs(5));
    signal("-CONT");
    assert!(
        took.is_some(),
        "the waiting learner still runs 5 s after SIGTERM"
    );
}

#[test]
fn a_head_refuses_a_max_batch_a_remote_learner_could_not_receive_before_it_starts() {
    let (dir, _, _, mut head) = run_head_with("learner-batch", None, &["--remote-learner"], |c| {
        c.replay.service.max_batch = 4096;
        c.replay.rate_limiter.tolerance = 4096.0;
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = head.try_wait().unwrap() {
            break status;
        }
        assert!(
            Instant::now() < deadline,
            "the head ran with an unsendable max_batch"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let stderr = std::fs::read_to_string(dir.join("head.stderr")).unwrap();
    assert!(!status.success(), "{stderr}");
    assert!(
        stderr.contains("replay.service.max_batch = 4096") && stderr.contains("at most"),
        "{stderr}"
    );
    assert!(
        !dir.join("run/logs").exists(),
        "roles were started: {stderr}"
    );
}
