//! The iceoryx2 weights channel between threads of this process, each test under its own
//! `service.name`: newest version only, late joiners served, no publish blocked by a
//! subscriber, corrupt payloads refused. Waits poll a condition up to a deadline.

use std::time::{Duration, Instant};

use unload_launcher::weights_ipc::channel::{IpcWeightsPublisher, IpcWeightsSubscriber};
use unload_replay::ReplayConfig;

/// How long a wait may take before the test fails.
const TIMEOUT: Duration = Duration::from_secs(10);

/// A replay config under a name of this test.
fn config(test: &str) -> ReplayConfig {
    let name = format!("unload-test/weights-channel-{}-{test}", std::process::id());
    ReplayConfig::from_toml_str(&format!(
        "[service]\nname = \"{name}\"\nsnapshot_path = \"\"\nmax_actors = 4\n"
    ))
    .unwrap()
}

/// Polls `done` every 2 ms until it holds, or panics with `what` after [`TIMEOUT`].
fn wait_until(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + TIMEOUT;
    while !done() {
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn weights_are_newest_only_reach_late_joiners_and_never_block() {
    // On a thread under a deadline: a publish that blocks fails the test, not hangs it.
    let checks = std::thread::spawn(weights_checks);
    let deadline = Instant::now() + 2 * TIMEOUT;
    while !checks.is_finished() {
        assert!(
            Instant::now() < deadline,
            "the weights checks hang (a blocked publish?)"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    if let Err(panic) = checks.join() {
        std::panic::resume_unwind(panic);
    }
}

fn weights_checks() {
    let config = config("newest");
    let weights =
        |version: u64| -> Vec<u8> { (0..50_000u64).map(|i| (i * 31 + version) as u8).collect() };
    let read = |sub: &IpcWeightsSubscriber, have: u64| {
        sub.newest(have, |v, bytes| Ok((v, bytes.to_vec())))
            .unwrap()
    };
    let mut publisher = IpcWeightsPublisher::open(&config.service).unwrap();
    publisher.publish(1, &weights(1)).unwrap();

    // Opened after the publish: gets version 1 at once (history of one), intact.
    let late = IpcWeightsSubscriber::open(&config.service).unwrap();
    publisher.serve_late_joiners();
    let mut got = None;
    wait_until("version 1 for a late subscriber", || {
        got = read(&late, 0);
        got.is_some()
    });
    assert_eq!(got, Some((1, weights(1))));

    // Two versions before it reads: only the newest.
    publisher.publish(2, &weights(2)).unwrap();
    publisher.publish(3, &weights(3)).unwrap();
    wait_until("version 3", || {
        got = read(&late, 1);
        got.is_some()
    });
    assert_eq!(got, Some((3, weights(3))));
    assert_eq!(read(&late, 3), None);

    // Two subscribers join at once; once one has version 3, the other's `newest`
    // with have = 3 returns None without reading.
    let current = IpcWeightsSubscriber::open(&config.service).unwrap();
    let witness = IpcWeightsSubscriber::open(&config.service).unwrap();
    publisher.serve_late_joiners();
    wait_until("version 3 for the witness", || {
        read(&witness, 0).is_some_and(|(v, _)| v == 3)
    });
    let none = current
        .newest(3, |v, _| -> anyhow::Result<()> {
            panic!("read called for version {v} though we have it")
        })
        .unwrap();
    assert!(none.is_none());

    // A subscriber that never reads blocks no publish.
    let slow = IpcWeightsSubscriber::open(&config.service).unwrap();
    for version in 4..54 {
        publisher.publish(version, &weights(version)).unwrap();
    }
    assert_eq!(read(&slow, 0), Some((53, weights(53))));
}

#[test]
fn weights_whose_checksum_does_not_match_are_refused() {
    let config = config("corrupt");
    let bytes: Vec<u8> = (0..10_000u32).map(|i| (i * 7) as u8).collect();
    let mut publisher = IpcWeightsPublisher::open(&config.service).unwrap();
    let subscriber = IpcWeightsSubscriber::open(&config.service).unwrap();
    // SAFETY: the closure initialises all of `out`, `bytes.len()` long.
    unsafe {
        publisher.publish_with(4, bytes.len(), |out| {
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), out.as_mut_ptr().cast(), bytes.len());
            crc32fast::hash(&bytes) ^ 1
        })
    }
    .unwrap();
    let mut error = None;
    wait_until("the corrupt version", || {
        match subscriber.newest(0, |_, _| Ok(())) {
            Ok(Some(())) => panic!("a payload with a wrong checksum was read"),
            Ok(None) => false,
            Err(e) => {
                error = Some(e.to_string());
                true
            }
        }
    });
    let error = error.unwrap();
    assert!(error.contains("version 4 arrived corrupt"), "{error}");
    // A reader that checks as it copies is handed the checksum that was sent.
    publisher.publish(5, &bytes).unwrap();
    let mut handed = None;
    wait_until("version 5", || {
        subscriber
            .newest_unverified(4, |version, payload, checksum| {
                handed = Some((version, payload.len(), checksum));
                Ok(())
            })
            .unwrap()
            .is_some()
    });
    assert_eq!(handed, Some((5, bytes.len(), crc32fast::hash(&bytes))));
}
