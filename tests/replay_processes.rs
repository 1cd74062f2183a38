//! The replay service with real processes over iceoryx2: two synthetic actors, the
//! service and a learner exchange transitions, batches and priority updates; one
//! actor is killed with SIGKILL and the rest keep working without losing any of the
//! survivor's transitions; SIGTERM snapshots, and a restarted service serves the
//! restored replay.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use unload_launcher::supervisor::{ChildGuard, metric_sum};
use unload_replay::{PrioritizedReplay, ReplayConfig};

mod common;
use common::remote;

const EXE: &str = env!("CARGO_BIN_EXE_unload");

/// A child process killed (and reaped) when dropped, so a failing test leaves none.
struct Guard(ChildGuard);

impl Guard {
    fn spawn(args: &[&str]) -> Self {
        let child = Command::new(EXE)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("cannot start the unload binary");
        Self(ChildGuard(child))
    }

    /// Waits up to `limit` for exit; returns success and the stdout.
    fn finish(mut self, limit: Duration) -> (bool, String) {
        let start = Instant::now();
        loop {
            if let Some(status) = self.0.try_wait().unwrap() {
                let mut out = String::new();
                self.0
                    .stdout
                    .take()
                    .unwrap()
                    .read_to_string(&mut out)
                    .unwrap();
                return (status.success(), out);
            }
            assert!(
                start.elapsed() < limit,
                "process {} did not exit within {limit:?}",
                self.0.id()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn signal(&self, signal: &str) {
        let ok = Command::new("kill")
            .args([signal, &self.0.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill {signal} failed");
    }
}

fn json(out: &str) -> serde_json::Value {
    serde_json::from_str(out.lines().last().expect("no output")).expect("not JSON")
}

struct TempDir(PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn write_config(dir: &Path) -> (String, ReplayConfig) {
    let text = format!(
        "[replay]\ncapacity = 20000\n\
         [rate_limiter]\nmin_size = 64\ntolerance = inf\n\
         [service]\nname = \"unload-test/procs-{}\"\nsnapshot_path = \"{}\"\nsnapshot_period_s = 0\n\
         max_actors = 4\nmax_batch = 64\ndead_node_check_ms = 100\n",
        std::process::id(),
        dir.join("replay.snapshot").display()
    );
    let path = dir.join("replay.toml");
    std::fs::write(&path, &text).unwrap();
    (
        path.to_str().unwrap().to_string(),
        ReplayConfig::from_toml_str(&text).unwrap(),
    )
}

#[test]
fn actors_service_and_learner_survive_a_killed_actor() {
    let dir =
        TempDir(std::env::temp_dir().join(format!("unload-replay-procs-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0).unwrap();
    let (config_path, config) = write_config(&dir.0);
    let config_arg = config_path.as_str();
    let limit = Duration::from_secs(60);

    let metrics = format!("127.0.0.1:{}", remote::free_port("127.0.0.1"));
    let service = Guard::spawn(&["replay", "--config", config_arg, "--metrics-addr", &metrics]);
    // Actor 1 would send for a long time; actor 2 sends 30 episodes of 42 transitions (a paper wall's), paced so
    // that it is still sending when actor 1 is killed.
    let victim = Guard::spawn(&[
        "replay-actor",
        "--config",
        config_arg,
        "--actor-id",
        "1",
        "--episodes",
        "100000",
        "--pause-us",
        "2000",
    ]);
    let survivor = Guard::spawn(&[
        "replay-actor",
        "--config",
        config_arg,
        "--actor-id",
        "2",
        "--episodes",
        "30",
        "--chunk",
        "4",
        "--pause-us",
        "5000",
    ]);
    let learner = Guard::spawn(&[
        "replay-learner",
        "--config",
        config_arg,
        "--batches",
        "300",
        "--batch-size",
        "32",
    ]);

    // Killed once it has delivered some transitions.
    let victims_inserts = || {
        let body = common::http_get(&metrics, "/metrics").ok()?;
        metric_sum(&body, "replay_actor_inserts_total{actor=\"1\"}").filter(|&n| n >= 8.0)
    };
    remote::wait_for(limit, "actor 1's first inserts", &dir.0, victims_inserts);
    let mut victim = victim;
    assert!(
        victim.0.try_wait().unwrap().is_none(),
        "actor 1 ended before it could be killed"
    );
    victim.0.kill().unwrap(); // SIGKILL
    victim.0.wait().unwrap();

    let (ok, out) = survivor.finish(limit);
    assert!(ok, "the surviving actor failed");
    let sent = json(&out)["sent"].as_u64().unwrap();
    assert_eq!(sent, 30 * 42);
    let (ok, out) = learner.finish(limit);
    assert!(ok, "the learner failed");
    assert_eq!(json(&out)["batches"], 300);

    service.signal("-TERM");
    let (ok, out) = service.finish(limit);
    assert!(ok, "the service failed");
    let summary = json(&out);
    assert_eq!(summary["lost"], 0, "{summary}");
    assert!(
        summary["priority_updates"].as_u64().unwrap() > 0,
        "{summary}"
    );

    // The SIGTERM snapshot holds every transition of the survivor exactly once.
    let replay =
        PrioritizedReplay::read_snapshot(&config.service.snapshot_path, &config.replay).unwrap();
    assert_eq!(replay.len() as u64, summary["size"].as_u64().unwrap());
    let mut seen: HashMap<(u32, u64, u16), u32> = HashMap::new();
    for key in replay.keys() {
        let t = replay.get(key).unwrap();
        *seen.entry((t.actor_id, t.episode_id, t.step)).or_default() += 1;
    }
    assert!(
        seen.values().all(|&n| n == 1),
        "a transition was stored twice"
    );
    for episode in 0..30 {
        for step in 0..42 {
            assert_eq!(
                seen.get(&(2, episode, step)),
                Some(&1),
                "survivor's episode {episode} step {step} is missing"
            );
        }
    }
    let victim_count = seen.keys().filter(|k| k.0 == 1).count();
    assert!(
        victim_count > 0,
        "the killed actor delivered nothing before it died"
    );

    // A restarted service loads the snapshot and serves it without any actor.
    let restarted = Guard::spawn(&["replay", "--config", config_arg]);
    let learner = Guard::spawn(&[
        "replay-learner",
        "--config",
        config_arg,
        "--batches",
        "5",
        "--batch-size",
        "32",
    ]);
    let (ok, _) = learner.finish(limit);
    assert!(ok, "the learner could not sample from the restored replay");
    restarted.signal("-TERM");
    let (ok, out) = restarted.finish(limit);
    assert!(ok, "the restarted service failed");
    assert_eq!(
        json(&out)["restored"].as_u64().unwrap(),
        replay.len() as u64
    );
}
