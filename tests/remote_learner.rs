//! A remote learner over Zenoh with real processes: a head (`unload train
//! --zenoh-listen --remote-learner`: replay, one local actor, the bridge, no learner)
//! and `unload learner --zenoh-connect` that cannot use shared memory (its own mount
//! namespace with an empty /dev/shm) and, where `ip netns` works, its own network
//! namespace joined to the head by a veth pair. Counters are polled with deadlines.

use std::path::Path;
use std::time::Duration;

mod common;
#[path = "common/remote.rs"]
mod remote;

use remote::{
    HEAD_IP, Netns, Proc, fresh_dir, free_port, get, isolated, labelled, metric, remote_host,
    start_head, still_running, wait_for, write_config,
};
use unload_actors::launcher::metric_sum;

/// `unload learner --zenoh-connect` with its own `--out` (resumed when present).
fn start_learner(dir: &Path, netns: Option<&Netns>, head: &str, port: u16) -> Proc {
    let args = format!(
        "learner --zenoh-connect tcp/{head}:{port} --out {} --resume-if-present --metrics-addr {}:0 --wait-s 90",
        dir.join("learner").display(),
        remote_host(netns)
    );
    isolated(dir, netns, "learner", &args)
}

/// `learner_updates_total` of the newest learner process (its last metrics line).
fn updates(dir: &Path) -> Option<f64> {
    let log = std::fs::read_to_string(dir.join("learner.stderr")).ok()?;
    let addr = log
        .lines()
        .filter_map(|l| l.strip_prefix("metrics on http://")?.strip_suffix("/metrics"))
        .last()?;
    metric_sum(&get(addr)?, "learner_updates_total")
}

#[test]
fn a_remote_learner_trains_the_head_and_resumes_after_kill_9() {
    let dir = fresh_dir("learner");
    write_config(&dir);
    let netns = Netns::create();
    let head_host = if netns.is_some() {
        HEAD_IP
    } else {
        "127.0.0.1"
    };
    let port = free_port(head_host);
    let mut head = start_head(&dir, head_host, port, "100000", &["--remote-learner"]);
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
    wait_for(wait, "a newer weights version at the local actor", &dir, || {
        version().filter(|v| *v > first)
    });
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
        let line = log.lines().find(|l| l.starts_with("learner: resumed at "))?;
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
    assert_eq!(
        metric(&dir, "bridge", "bridge_refused_total{reason=\"malformed\"}"),
        None
    );
    let bridge = std::fs::read_to_string(dir.join("run/logs/bridge.log")).unwrap();
    assert!(bridge.contains("remote learner"), "{bridge}");
    let head_log = std::fs::read_to_string(dir.join("head.stderr")).unwrap();
    assert!(!head_log.contains("learner crashed"), "{head_log}");
}
