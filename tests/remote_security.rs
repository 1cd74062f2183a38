//! The head's Zenoh link against outsiders, with real processes: a head (`unload train
//! --zenoh-listen quic/...`, mutual TLS) and Zenoh sessions of the test. Only a certificate of the
//! run's CA, valid now, gets in; no peer can answer in the head's place; plain TCP off
//! loopback and bad endpoints are refused before any role starts.

use std::process::Command;
use std::time::{Duration, SystemTime};

use unload_launcher::zenoh_link::CertRole;
use unload_remote::credentials::{CertPlan, make_credentials};

mod common;
use common::remote::*;

const DAY: Duration = Duration::from_secs(86_400);

/// Credentials of actor `id` in `out`, with a CA of their own unless `ca_of` is given
/// (then its CA signs them), valid over `valid`.
fn actor_credentials(
    out: &std::path::Path,
    ca_of: Option<&std::path::Path>,
    id: u32,
    valid: std::ops::Range<SystemTime>,
) {
    if let Some(ca) = ca_of {
        std::fs::create_dir_all(out).unwrap();
        for file in ["ca.crt", "ca.key"] {
            std::fs::copy(ca.join(file), out.join(file)).unwrap();
        }
    }
    let plan = CertPlan {
        actors: id..id + 1,
        learner: false,
        head_names: vec!["127.0.0.1".into()],
        valid,
    };
    make_credentials(out, &plan).unwrap();
}

#[test]
fn only_the_runs_valid_certificates_get_in_and_none_answers_for_the_head() {
    let (dir, _, port, mut head) = run_head("security", None, &[]);
    let tls = dir.join("tls");
    let run = Hostile::connect(&dir, port, CertRole::Actor(100));
    let config = wait_for(Duration::from_secs(120), "the head's config", &dir, || {
        run.ask("config", Vec::new()).ok()
    });
    let served = std::fs::read(dir.join("run/config.toml")).unwrap();
    assert_eq!(config, served);

    let now = SystemTime::now();
    let wait = Duration::from_secs(5);
    // Plain TCP to the head's port (QUIC).
    let plain = Hostile::try_connect(port, "tcp", None, CertRole::Actor(100), wait);
    assert!(plain.is_err(), "plain TCP got a session");
    // Another CA's certificate (the client still trusts the head's CA).
    let stranger = dir.join("stranger");
    actor_credentials(&stranger, None, 101, now - DAY..now + DAY);
    std::fs::copy(tls.join("ca.crt"), stranger.join("ca.crt")).unwrap();
    let other_ca = Hostile::try_connect(port, "quic", Some(&stranger), CertRole::Actor(101), wait);
    assert!(other_ca.is_err(), "another CA's certificate got a session");
    // The run's CA, but expired.
    let expired = dir.join("expired");
    actor_credentials(&expired, Some(&tls), 102, now - 10 * DAY..now - DAY);
    let stale = Hostile::try_connect(port, "quic", Some(&expired), CertRole::Actor(102), wait);
    assert!(stale.is_err(), "an expired certificate got a session");
    // The same CA, valid now: in.
    let fresh = dir.join("fresh");
    actor_credentials(&fresh, Some(&tls), 103, now - DAY..now + DAY);
    let added = Hostile::try_connect(port, "quic", Some(&fresh), CertRole::Actor(103), wait)
        .expect("a valid certificate of the run's CA gets in");
    assert_eq!(added.ask("config", Vec::new()), Ok(served.clone()));

    // A peer of the run declares the head's config service: its answer reaches no one.
    let _rogue = run.answer_as_head("config", b"rogue");
    let other = Hostile::connect(&dir, port, CertRole::Actor(101)).patience(Duration::from_secs(3));
    assert_eq!(other.answers("config"), vec![served]);
    // No remote learner on this head: the learner's certificate may ask nothing.
    let learner = Hostile::connect(&dir, port, CertRole::Learner).patience(Duration::from_secs(3));
    assert_eq!(learner.ask("config", Vec::new()), Err(None));
    assert!(still_running(&mut head));
}

#[test]
fn plaintext_off_loopback_and_bad_endpoints_are_refused_before_any_role_starts() {
    let dir = common::fresh_dir("link-refused");
    std::fs::write(dir.join("train.toml"), common::small_quick_config(|_| {})).unwrap();
    let cases: [(&[&str], &str); 6] = [
        (
            &["train", "--zenoh-listen", "tls/127.0.0.1:7447"],
            "zenoh#2557",
        ),
        (
            &["train", "--zenoh-listen", "tcp/0.0.0.0:7447"],
            "unload certs",
        ),
        (
            &["train", "--zenoh-listen", "tcp/10.1.2.3:7447"],
            "--insecure-plaintext",
        ),
        (
            &["train", "--zenoh-listen", "tcp/127.0.0.1:nope"],
            "the port",
        ),
        (
            &["train", "--zenoh-listen", "quic/0.0.0.0:7447"],
            "--tls DIR",
        ),
        (
            &[
                "train",
                "--zenoh-listen",
                "quic/0.0.0.0:7447",
                "--tls",
                "missing",
            ],
            "ca.crt",
        ),
    ];
    for (args, says) in cases {
        let output = Command::new(UNLOAD)
            .args(args)
            .args(["--config", "train.toml", "--out", "run", "--steps", "100"])
            .current_dir(&dir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{args:?} started");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(!dir.join("run").exists(), "{args:?} started a role");
    }
    let actor = Command::new(UNLOAD)
        .args(["actor", "--zenoh-connect", "tcp/10.1.2.3:7447", "--id", "3"])
        .output()
        .unwrap();
    assert!(!actor.status.success());
    assert!(String::from_utf8_lossy(&actor.stderr).contains("plain TCP off loopback"));
}
