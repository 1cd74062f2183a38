//! The multi-process system as a user runs it: `unload train --actors N` with real
//! processes (replay, learner, actors on the real simulator) over real iceoryx2, real
//! HTTP metrics checked by `promtool`, a real Prometheus scraping through file_sd,
//! roles killed with -9, SIGTERM to the launcher, and the same first episode as
//! single-process mode. The tests run one at a time (each is a whole system).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use unload_launcher::supervisor::RoleKind;
use unload_launcher::supervisor::inspect::run_processes;
use unload_launcher::supervisor::metric_sum;
use unload_launcher::training_config::TrainConfig;
use unload_replay::PrioritizedReplay;

mod common;

const UNLOAD: &str = env!("CARGO_BIN_EXE_unload");
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// A small network and replay so a run takes seconds, checkpoints every 10 updates;
/// `change` edits it on top.
fn write_config(dir: &Path, change: impl FnOnce(&mut TrainConfig)) -> PathBuf {
    let config = common::small_quick_config(|c| {
        c.schedule.checkpoint_every_updates = 10;
        change(c);
    });
    let path = dir.join("train.toml");
    std::fs::write(&path, config).unwrap();
    path
}

/// `unload train` with `dir`'s train.toml on its run directory `run`, to the end.
fn train_on_run(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(UNLOAD)
        .args(["train", "--config", "train.toml", "--out", "run"])
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

/// A launched `unload train`; killed (with every role) if the test fails first.
struct Launch {
    child: Option<Child>,
    dir: PathBuf,
    out: PathBuf,
}

impl Launch {
    fn start(dir: &Path, run: &str, args: &[&str]) -> Self {
        let out = dir.join(run);
        let stdout = std::fs::File::create(dir.join(format!("{run}.stdout"))).unwrap();
        let stderr = std::fs::File::create(dir.join(format!("{run}.stderr"))).unwrap();
        std::fs::create_dir_all(&out).unwrap();
        let out = std::fs::canonicalize(out).unwrap();
        let child = Command::new(UNLOAD)
            .arg("train")
            .args(["--config", "train.toml", "--out", run, "--json"])
            .args(args)
            .current_dir(dir)
            .stdout(stdout)
            .stderr(stderr)
            .spawn()
            .unwrap();
        Self {
            child: Some(child),
            dir: dir.to_path_buf(),
            out,
        }
    }

    fn stderr(&self) -> String {
        let run = self.out.file_name().unwrap().to_string_lossy();
        std::fs::read_to_string(self.dir.join(format!("{run}.stderr"))).unwrap_or_default()
    }

    /// Waits for the exit (at most `limit`), asserts success, returns the JSON summary.
    fn finish(&mut self, limit: Duration) -> serde_json::Value {
        let (status, summary) = self.exit(limit);
        assert!(
            status.success(),
            "unload train failed ({status}):\n{}",
            self.stderr()
        );
        summary
    }

    /// Waits for the exit (at most `limit`): its status and the JSON summary.
    fn exit(&mut self, limit: Duration) -> (std::process::ExitStatus, serde_json::Value) {
        let mut child = self.child.take().unwrap();
        let deadline = Instant::now() + limit;
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                panic!(
                    "the run did not finish within {limit:?}:\n{}",
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(100));
        };
        let run = self.out.file_name().unwrap().to_string_lossy();
        let stdout = std::fs::read_to_string(self.dir.join(format!("{run}.stdout"))).unwrap();
        let summary = serde_json::from_str(stdout.lines().last().unwrap_or_default())
            .unwrap_or_else(|e| panic!("no JSON summary ({e}): {stdout}\n{}", self.stderr()));
        (status, summary)
    }

    fn signal(&self, signal: &str) {
        let pid = self.child.as_ref().unwrap().id().to_string();
        assert!(
            Command::new("kill")
                .args([signal, &pid])
                .status()
                .unwrap()
                .success()
        );
    }

    /// Every endpoint of prometheus-targets.json: (role, address).
    fn targets(&self) -> Vec<(String, String)> {
        common::targets(&self.out)
    }

    fn address(&self, role: &str) -> Option<String> {
        self.targets()
            .into_iter()
            .find(|(r, _)| r == role)
            .map(|(_, a)| a)
    }

    /// A metric of `role` (summed over label sets), if it answers.
    fn metric(&self, role: &str, name: &str) -> Option<f64> {
        let body = common::http_get(&self.address(role)?, "/metrics").ok()?;
        metric_sum(&body, name)
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        for pid in pids_running_in(&self.out) {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
    }
}

/// The live processes of the run in `out` (its roles and launcher).
fn pids_running_in(out: &Path) -> Vec<u32> {
    run_processes(out).into_iter().map(|(_, pid)| pid).collect()
}

/// The pid of the run's `role`.
fn role_pid(out: &Path, role: RoleKind) -> u32 {
    run_processes(out)
        .into_iter()
        .find_map(|(r, pid)| (r == role).then_some(pid))
        .unwrap_or_else(|| panic!("no {} process of {}", role.name(), out.display()))
}

fn kill9(pid: u32) {
    assert!(
        Command::new("kill")
            .args(["-9", &pid.to_string()])
            .status()
            .unwrap()
            .success()
    );
}

#[test]
fn a_run_trains_and_every_role_is_scraped_by_promtool_and_prometheus() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::fresh_dir("launcher-scraped");
    // Full updates: the learner's pace keeps the run up (about 30 s) while Prometheus
    // finds and scrapes every role (with a quarter of an update per step it ended first).
    write_config(&dir, |_| {});
    let mut run = Launch::start(&dir, "run", &["--actors", "2", "--steps", "200"]);
    let roles = ["launcher", "replay", "learner", "actor-0", "actor-1"];
    let targets = common::wait_for(Duration::from_secs(120), "every role's endpoint", || {
        let targets = run.targets();
        roles
            .iter()
            .all(|r| targets.iter().any(|(role, _)| role == r))
            .then_some(targets)
    });
    for (role, addr) in &targets {
        let body =
            common::http_get(addr, "/metrics").unwrap_or_else(|e| panic!("{role} at {addr}: {e}"));
        if role == "launcher" {
            // Every started role's restart counter is there from the start, at 0.
            for started in ["replay", "learner", "actor"] {
                let zero = format!("launcher_restarts_total{{role=\"{started}\"}} 0");
                assert!(body.lines().any(|l| l == zero), "{zero}:\n{body}");
            }
        }
        let mut promtool = Command::new("promtool")
            .args(["check", "metrics"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("promtool (Debian's prometheus package; scripts/setup.sh installs it)");
        promtool
            .stdin
            .take()
            .unwrap()
            .write_all(body.as_bytes())
            .unwrap();
        let checked = promtool.wait_with_output().unwrap();
        assert!(
            checked.status.success(),
            "promtool check metrics failed for {role}:\n{}{}",
            String::from_utf8_lossy(&checked.stdout),
            String::from_utf8_lossy(&checked.stderr)
        );
    }

    // A real Prometheus finds every role through file_sd and scrapes it.
    let listen = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let prometheus_addr = listen.local_addr().unwrap().to_string();
    drop(listen);
    std::fs::write(
        dir.join("prometheus.yml"),
        format!(
            "global:\n  scrape_interval: 1s\nscrape_configs:\n  - job_name: unload\n    file_sd_configs:\n      - files: ['{}']\n        refresh_interval: 1s\n",
            run.out.join("prometheus-targets.json").display()
        ),
    )
    .unwrap();
    let mut prometheus = Command::new("prometheus")
        .arg(format!(
            "--config.file={}",
            dir.join("prometheus.yml").display()
        ))
        .arg(format!(
            "--storage.tsdb.path={}",
            dir.join("tsdb").display()
        ))
        .arg(format!("--web.listen-address={prometheus_addr}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("prometheus (Debian's prometheus package; scripts/setup.sh installs it)");
    let up = common::wait_for(
        Duration::from_secs(60),
        "Prometheus: up == 1 for every role",
        || {
            let body = common::http_get(&prometheus_addr, "/api/v1/query?query=up").ok()?;
            let answer: serde_json::Value = serde_json::from_str(&body).ok()?;
            let results = answer["data"]["result"].as_array()?.clone();
            let up = |r: &str| {
                results.iter().any(|s| {
                    let labels = &s["metric"];
                    let role = match labels["actor"].as_str() {
                        Some(id) => format!("{}-{id}", labels["role"].as_str().unwrap_or("")),
                        None => labels["role"].as_str().unwrap_or("").to_string(),
                    };
                    role == r && s["value"][1] == "1"
                })
            };
            roles.iter().all(|r| up(r)).then_some(results.len())
        },
    );
    let _ = prometheus.kill();
    let _ = prometheus.wait();
    assert!(up >= roles.len());

    let summary = run.finish(Duration::from_secs(600));
    assert_eq!(summary["complete"], true, "{summary}");
    assert!(summary["env_steps"].as_u64().unwrap() >= 200, "{summary}");
    assert!(summary["updates"].as_u64().unwrap() > 0, "{summary}");
    assert_eq!(summary["lost"], 0, "{summary}");
    // The replay takes from the actors in turn: none is starved while the rate
    // limiter holds inserts back.
    let steps: Vec<u64> = summary["actors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["env_steps"].as_u64().unwrap())
        .collect();
    let (least, most) = (steps.iter().min().unwrap(), steps.iter().max().unwrap());
    assert!(3 * least >= *most, "an actor was starved: {steps:?}");
    for actor in summary["actors"].as_array().unwrap() {
        assert!(
            actor["weights_version"].as_u64().unwrap() > 0,
            "actor {} never got weights the learner published after its start: {summary}",
            actor["id"]
        );
    }
    let csv = std::fs::read_to_string(run.out.join("metrics.csv")).unwrap();
    assert!(
        csv.lines().count() >= 2,
        "metrics.csv has evaluation rows:\n{csv}"
    );
    assert!(run.out.join("curves.png").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_role_killed_with_sigkill_is_restarted_and_the_run_completes() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::fresh_dir("launcher-killed");
    write_config(&dir, |c| c.replay.service.snapshot_period_s = 2);
    let mut run = Launch::start(&dir, "run", &["--actors", "2", "--steps", "250"]);
    let minute = Duration::from_secs(180);
    let restarts = |run: &Launch, role: &str| {
        let body = common::http_get(&run.address("launcher")?, "/metrics").ok()?;
        let line = body
            .lines()
            .find(|l| l.starts_with(&format!("launcher_restarts_total{{role=\"{role}\"}}")))?;
        line.rsplit(' ').next()?.parse::<f64>().ok()
    };

    common::wait_for(minute, "60 transitions in the replay", || {
        (run.metric("replay", "replay_inserts_total")? >= 60.0).then_some(())
    });
    kill9(role_pid(&run.out, RoleKind::Actor(0)));
    common::wait_for(minute, "the actor's restart", || {
        (restarts(&run, "actor")? >= 1.0).then_some(())
    });

    let before = common::wait_for(minute, "25 learner updates", || {
        let updates = run.metric("learner", "learner_updates_total")?;
        (updates >= 25.0).then_some(updates)
    });
    kill9(role_pid(&run.out, RoleKind::Learner));
    common::wait_for(minute, "the learner's restart", || {
        (restarts(&run, "learner")? >= 1.0).then_some(())
    });
    let log = run.out.join("logs/learner.log");
    let resumed: f64 = common::wait_for(minute, "the learner resuming", || {
        let text = std::fs::read_to_string(&log).ok()?;
        let line = text
            .lines()
            .find(|l| l.starts_with("learner: resumed at "))?;
        line.split_whitespace().nth(3)?.parse().ok()
    });
    assert!(
        resumed + 10.0 >= before,
        "the learner went back from {before} to {resumed} updates: more than its checkpoint interval (10)"
    );

    let inserted = run.metric("replay", "replay_inserts_total").unwrap();
    kill9(role_pid(&run.out, RoleKind::Replay));
    common::wait_for(minute, "the replay's restart", || {
        (restarts(&run, "replay")? >= 1.0).then_some(())
    });
    let log = run.out.join("logs/replay.log");
    let restored: f64 = common::wait_for(minute, "the replay restoring its snapshot", || {
        let text = std::fs::read_to_string(&log).ok()?;
        let starts: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("replay: serving"))
            .collect();
        let line = starts.get(1)?;
        line.split('(')
            .nth(1)?
            .split_whitespace()
            .next()?
            .parse()
            .ok()
    });
    // A snapshot may be newer than the last scrape: only that it was used is certain.
    assert!(
        restored > 0.0,
        "restored {restored} transitions (about {inserted} were inserted)"
    );

    let summary = run.finish(Duration::from_secs(900));
    assert_eq!(summary["complete"], true, "{summary}");
    // The killed actor's restart went on with its next episode: no step of any
    // episode was delivered twice.
    let config = TrainConfig::from_path(&run.out.join("config.toml")).unwrap();
    let replay =
        PrioritizedReplay::read_snapshot(&run.out.join("replay.snapshot"), &config.replay.replay)
            .unwrap();
    let mut steps = std::collections::HashSet::new();
    for key in replay.keys() {
        let t = replay.get(key).unwrap();
        assert!(
            steps.insert((t.actor_id, t.episode_id, t.step)),
            "actor {} episode {} step {} is in the replay twice",
            t.actor_id,
            t.episode_id,
            t.step
        );
    }
    assert_eq!(summary["restarts"]["actor"], 1, "{summary}");
    assert_eq!(summary["restarts"]["learner"], 1, "{summary}");
    assert_eq!(summary["restarts"]["replay"], 1, "{summary}");
    assert!(summary["env_steps"].as_u64().unwrap() >= 250, "{summary}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sigterm_stops_every_role_and_the_run_resumes_cleanly() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::fresh_dir("launcher-sigterm");
    write_config(&dir, common::few_updates);
    let mut run = Launch::start(&dir, "run", &["--actors", "2", "--steps", "100000"]);
    common::wait_for(Duration::from_secs(180), "3 learner updates", || {
        (run.metric("learner", "learner_updates_total")? >= 3.0).then_some(())
    });
    assert_eq!(
        pids_running_in(&run.out).len(),
        4,
        "replay, learner, 2 actors"
    );
    // A second run on the same directory is refused while this one lives, and touches
    // nothing of it (config, shared memory, roles).
    let second_run = train_on_run(&dir, &["--actors", "1", "--resume-if-present"]);
    let refusal = String::from_utf8_lossy(&second_run.stderr);
    assert!(
        !second_run.status.success() && refusal.contains("in use by another run"),
        "{refusal}"
    );
    // So is a role started by hand on its directory, with or without a token.
    let launcher = run.child.as_ref().unwrap().id();
    for (role, token) in [
        (
            &[
                "learner",
                "--config",
                "run/config.toml",
                "--out",
                "run",
                "--resume-if-present",
            ][..],
            None,
        ),
        (&["replay", "--train-config", "run/config.toml"][..], None),
        (
            &["actor", "--config", "run/config.toml", "--id", "9"][..],
            Some("another-run"),
        ),
    ] {
        let mut hand = Command::new(UNLOAD);
        hand.args(role).current_dir(&dir);
        if role[0] == "actor" {
            hand.args(["--state", "run/actors/actor-9.json"]);
        }
        if let Some(token) = token {
            hand.env("UNLOAD_RUN_TOKEN", token);
        }
        let hand = hand.output().unwrap();
        let refusal = String::from_utf8_lossy(&hand.stderr);
        let expected = match token {
            None => format!("in use by another run (pid {launcher})"),
            Some(_) => format!("belongs to another run (pid {launcher})"),
        };
        assert!(
            !hand.status.success() && refusal.contains(&expected),
            "{role:?}: {refusal}"
        );
    }
    assert!(!run.out.join("actors/actor-9.json").exists());
    assert_eq!(
        pids_running_in(&run.out).len(),
        4,
        "the first run's roles live on"
    );
    run.signal("-TERM");
    let first = run.finish(Duration::from_secs(120));
    assert_eq!(first["complete"], false, "{first}");
    let left = pids_running_in(&run.out);
    assert!(left.is_empty(), "processes left behind: {left:?}");
    assert!(run.out.join("checkpoint").is_dir() && run.out.join("replay.snapshot").is_file());

    // The same run continues in the same directory (no stale shared memory in the way).
    let steps = (first["env_steps"].as_u64().unwrap() + 60).to_string();
    let mut second = Launch::start(
        &dir,
        "run",
        &["--actors", "2", "--steps", &steps, "--resume-if-present"],
    );
    let resumed = second.finish(Duration::from_secs(600));
    assert_eq!(resumed["complete"], true, "{resumed}");
    // The learner went on from the checkpoint SIGTERM made, not from scratch.
    let log = std::fs::read_to_string(second.out.join("logs/learner.log")).unwrap();
    let at: u64 = log
        .lines()
        .find_map(|l| l.strip_prefix("learner: resumed at "))
        .and_then(|rest| rest.split_whitespace().next()?.parse().ok())
        .unwrap_or_else(|| panic!("the second learner did not resume:\n{log}"));
    assert_eq!(at, first["updates"].as_u64().unwrap(), "{first}");
    // Episodes never go back (60 more steps need not finish one).
    assert!(resumed["episodes"].as_u64().unwrap() >= first["episodes"].as_u64().unwrap());
    assert!(resumed["env_steps"].as_u64().unwrap() >= first["env_steps"].as_u64().unwrap() + 60);
    // Without --resume-if-present a used directory is refused with a clear error.
    let refused = train_on_run(&dir, &["--actors", "1"]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume-if-present"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_failed_final_snapshot_fails_the_run_a_restarting_learner_keeps_its_progress_and_a_corrupt_checkpoint_stops_it_at_once()
 {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::fresh_dir("launcher-failed-snapshot");
    write_config(&dir, |_| {});
    let mut run = Launch::start(&dir, "run", &["--actors", "1", "--steps", "100000"]);
    let checkpoint = run.out.join("checkpoint/checkpoint.json");
    common::wait_for(Duration::from_secs(180), "the first checkpoint", || {
        checkpoint.is_file().then_some(())
    });
    // A directory where the snapshot goes: its final write cannot replace it.
    let snapshot = run.out.join("replay.snapshot");
    let _ = std::fs::remove_file(&snapshot);
    std::fs::create_dir_all(snapshot.join("in-the-way")).unwrap();
    // The learner is killed and the run stopped while it restarts: the summary still
    // has the checkpoint's progress.
    let checkpointed =
        common::wait_for(Duration::from_secs(10), "the checkpoint's updates", || {
            let text = std::fs::read_to_string(&checkpoint).ok()?;
            serde_json::from_str::<serde_json::Value>(&text).ok()?["updates"].as_u64()
        });
    kill9(role_pid(&run.out, RoleKind::Learner));
    run.signal("-TERM");
    let (status, summary) = run.exit(Duration::from_secs(120));
    assert!(!status.success(), "{summary}");
    assert_eq!(summary["complete"], false, "{summary}");
    let failed = summary["failed_stops"].to_string();
    assert!(
        failed.contains("replay exited with code") && failed.contains("replay.snapshot"),
        "{failed}"
    );
    assert!(!failed.contains("learner"), "{failed}");
    assert!(
        summary["updates"].as_u64().unwrap() >= checkpointed.max(1),
        "{summary}"
    );
    assert!(summary["env_steps"].as_u64().unwrap() > 0, "{summary}");
    assert!(
        run.stderr().contains("the run is not complete"),
        "{}",
        run.stderr()
    );

    // A corrupt checkpoint fails the learner's start the same way every time: the run
    // stops at once with its message instead of restarting it.
    std::fs::remove_dir_all(&snapshot).unwrap();
    let online = run.out.join("checkpoint/online.safetensors");
    let mut bytes = std::fs::read(&online).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x01;
    std::fs::write(&online, bytes).unwrap();
    let resumed = train_on_run(
        &dir,
        &["--actors", "1", "--steps", "100000", "--resume-if-present"],
    );
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    assert!(!resumed.status.success(), "{stderr}");
    assert!(
        stderr.contains("learner cannot start")
            && stderr.contains("online.safetensors")
            && !stderr.contains("restarting it"),
        "{stderr}"
    );
    assert!(pids_running_in(&run.out).is_empty());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn one_actor_plays_the_same_first_episode_in_both_modes() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::fresh_dir("launcher-same-episode");
    // The whole first episode (at most 42 decisions on the paper wall) in the random phase.
    let config = write_config(&dir, |c| c.schedule.random_steps = 60);
    let single = Command::new(UNLOAD)
        .args([
            "train",
            "--single-process",
            "--config",
            "train.toml",
            "--steps",
            "45",
        ])
        .args(["--seed", "5", "--out", "single"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert!(
        single.status.success(),
        "{}",
        String::from_utf8_lossy(&single.stderr)
    );
    Launch::start(
        &dir,
        "multi",
        &["--actors", "1", "--steps", "45", "--seed", "5"],
    )
    .finish(Duration::from_secs(300));

    let params = TrainConfig::from_path(&config).unwrap().replay.replay;
    let first_episode = |run: &str| {
        let replay = unload_replay::PrioritizedReplay::read_snapshot(
            &dir.join(run).join("replay.snapshot"),
            &params,
        )
        .unwrap();
        let mut steps: Vec<(u16, u16, u32, u32)> = replay
            .keys()
            .map(|k| replay.get(k).unwrap())
            .filter(|t| t.actor_id == 0 && t.episode_id == 0)
            .map(|t| (t.step, t.action, t.reward.to_bits(), t.discount.to_bits()))
            .collect();
        steps.sort();
        steps
    };
    let (single, multi) = (first_episode("single"), first_episode("multi"));
    assert!(
        single
            .last()
            .is_some_and(|last| f32::from_bits(last.3) == 0.0),
        "the single-process snapshot holds a whole first episode: {single:?}"
    );
    assert_eq!(single, multi, "same seed, same actions and rewards");
    std::fs::remove_dir_all(&dir).unwrap();
}
