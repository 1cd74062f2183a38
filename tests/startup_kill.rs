//! A learner killed with -9 at moments of its start-up (before, while and after it joins
//! iceoryx2) is restarted each time, the run completes, and it leaves no file in
//! /dev/shm or /tmp/iceoryx2. Its own test binary: the IPC-file check is global.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use unload_deployment::launcher::inspect::{Role, ipc_files, run_processes};

/// The pid of the run's learner process, if one lives.
fn learner_pid(out: &Path) -> Option<u32> {
    run_processes(out)
        .into_iter()
        .find_map(|(role, pid)| (role == Role::Learner).then_some(pid))
}

#[test]
fn a_learner_killed_during_start_up_is_restarted_and_leaves_no_ipc_file() {
    let before = ipc_files();
    let out = std::env::temp_dir().join(format!("unload-startup-kill-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let launcher = Command::new(env!("CARGO_BIN_EXE_unload"))
        .args([
            "train", "--actors", "2", "--preset", "quick", "--steps", "300", "--json",
        ])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut killed = None;
    // How long after its start each incarnation dies: from before it opens its
    // iceoryx2 node to after it has connected.
    for after_ms in [100, 200, 300, 500, 800, 1200] {
        let deadline = Instant::now() + Duration::from_secs(120);
        let pid = loop {
            match learner_pid(&out) {
                Some(pid) if Some(pid) != killed => break pid,
                _ if Instant::now() > deadline => panic!("no new learner within 120 s"),
                _ => std::thread::sleep(Duration::from_millis(5)),
            }
        };
        std::thread::sleep(Duration::from_millis(after_ms));
        let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        killed = Some(pid);
    }
    let output = launcher.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "the run failed: {stdout}");
    let summary: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap();
    assert_eq!(summary["complete"], true, "{summary}");
    assert_eq!(summary["restarts"]["learner"], 6, "{summary}");
    let left: Vec<String> = ipc_files().difference(&before).cloned().collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    std::fs::remove_dir_all(&out).unwrap();
}
