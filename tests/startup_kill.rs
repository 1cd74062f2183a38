//! A learner killed with -9 at moments of its start-up (before it opens anything, once
//! its metrics endpoint is up, once it is built and opens its iceoryx2 node, and once the
//! replay has served it) is restarted each time, the run completes, and it leaves no
//! file of its own in /dev/shm or /tmp/iceoryx2.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use unload_launcher::supervisor::RoleKind;
use unload_launcher::supervisor::inspect::{ipc_files, run_processes};
use unload_launcher::training_config::TrainConfig;
use unload_replay::transport::ipc::IpcNamespace;

mod common;

/// A moment of a learner's start-up, each seen in what the run shows.
#[derive(Clone, Copy, Debug)]
enum Moment {
    /// Its process exists.
    Spawned,
    /// Its log says where its metrics are served.
    MetricsUp,
    /// Its log says it is built (resumed or started); it opens iceoryx2 next.
    Built,
    /// The replay has sent it a batch.
    Served,
}

/// The pid of the run's learner process, if one lives.
fn learner_pid(out: &Path) -> Option<u32> {
    run_processes(out)
        .into_iter()
        .find_map(|(role, pid)| (role == RoleKind::Learner).then_some(pid))
}

/// How many lines of the learner's log (every incarnation's) contain `needle`.
fn log_lines(out: &Path, needle: &str) -> usize {
    let log = std::fs::read_to_string(out.join("logs/learner.log")).unwrap_or_default();
    log.lines().filter(|l| l.contains(needle)).count()
}

/// What the run shows of `moment`, as a count that grows when it happens.
fn reading(out: &Path, moment: Moment) -> f64 {
    match moment {
        Moment::Spawned => 0.0,
        Moment::MetricsUp => log_lines(out, "metrics on http://") as f64,
        Moment::Built => {
            (log_lines(out, "learner: started") + log_lines(out, "learner: resumed")) as f64
        }
        Moment::Served => common::metric(out, "replay", "replay_batches_total").unwrap_or(0.0),
    }
}

#[test]
fn a_learner_killed_during_start_up_is_restarted_and_leaves_no_ipc_file() {
    use Moment::*;
    let before = ipc_files();
    let dir = common::fresh_dir("startup-kill");
    let (config, out) = (dir.join("train.toml"), dir.join("run"));
    std::fs::write(&config, common::small_quick_config(|_| {})).unwrap();
    let launcher = Command::new(env!("CARGO_BIN_EXE_unload"))
        .args([
            "train", "--actors", "2", "--steps", "150", "--json", "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut killed = None;
    let moments = [Spawned, MetricsUp, Built, Served];
    for moment in moments {
        let deadline = Instant::now() + Duration::from_secs(120);
        // The launcher starts the next learner only once the last one's log is written
        // whole, so what the log shows from here on is this incarnation's: it is read
        // within a millisecond of the process appearing, long before a new process has
        // loaded libtorch and printed its first line.
        let pid = loop {
            match learner_pid(&out) {
                Some(pid) if Some(pid) != killed => break pid,
                _ if Instant::now() > deadline => panic!("no new learner within 120 s"),
                _ => std::thread::sleep(Duration::from_millis(1)),
            }
        };
        let start = reading(&out, moment);
        while !matches!(moment, Spawned) && reading(&out, moment) <= start {
            assert!(
                Instant::now() < deadline,
                "learner {pid} never reached {moment:?}"
            );
            std::thread::sleep(Duration::from_millis(1));
        }
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        killed = Some(pid);
    }
    let output = launcher.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "the run failed: {stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap();
    assert_eq!(summary["complete"], true, "{summary}");
    assert_eq!(summary["restarts"]["learner"], moments.len(), "{summary}");
    // Other tests may run beside this one, each in a namespace of its own: what must
    // not be left is a file of this run's namespace, or of none.
    let config = TrainConfig::from_path(&out.join("config.toml")).unwrap();
    let namespace = IpcNamespace::of(&config.replay.service);
    let left: Vec<String> = ipc_files()
        .difference(&before)
        .filter(|f| {
            let path = Path::new(f.as_str());
            namespace.holds(path) || IpcNamespace::owning(path).is_none()
        })
        .cloned()
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}
