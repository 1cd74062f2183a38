//! A learner killed with -9 at moments of its start-up (before, while and after it joins
//! iceoryx2) is restarted each time, the run completes, and it leaves no file in
//! /dev/shm or /tmp/iceoryx2. Its own test binary: the IPC-file check is global.

use std::collections::BTreeSet;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn ipc_files() -> BTreeSet<String> {
    fn walk(dir: &Path, out: &mut BTreeSet<String>) {
        for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(&path, out);
            } else {
                out.insert(path.to_string_lossy().into_owned());
            }
        }
    }
    let mut files = BTreeSet::new();
    walk(Path::new("/dev/shm"), &mut files);
    walk(Path::new("/tmp/iceoryx2"), &mut files);
    files
}

/// The pid of the run's learner process, if one lives.
fn learner_pid(out: &Path) -> Option<u32> {
    let needle = out.to_string_lossy().to_string();
    std::fs::read_dir("/proc")
        .ok()?
        .flatten()
        .find_map(|entry| {
            let pid: u32 = entry.file_name().to_str()?.parse().ok()?;
            let stat = std::fs::read_to_string(entry.path().join("stat")).ok()?;
            if stat.rsplit_once(") ")?.1.starts_with('Z') {
                return None;
            }
            let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
            let args: Vec<String> = cmdline
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            (args.get(1).map(String::as_str) == Some("learner")
                && args.iter().any(|a| a.contains(&needle)))
            .then_some(pid)
        })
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
