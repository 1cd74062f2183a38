//! What a run leaves on this machine: its processes, found in /proc by the run
//! directory on their command line, and the IPC files (the soak and the crash tests
//! check that none is left behind).

use std::collections::BTreeSet;
use std::path::Path;

use super::RoleKind;

/// The live (not zombie) processes of the run in `dir` (absolute), by role.
pub fn run_processes(dir: &Path) -> Vec<(RoleKind, u32)> {
    let dir = dir.to_string_lossy();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut found: Vec<(RoleKind, u32)> = entries
        .flatten()
        .filter_map(|entry| {
            let pid: u32 = entry.file_name().to_str()?.parse().ok()?;
            let stat = std::fs::read_to_string(entry.path().join("stat")).ok()?;
            // The state follows the parenthesised command name.
            if stat.rsplit_once(") ")?.1.starts_with('Z') {
                return None;
            }
            let cmdline = std::fs::read(entry.path().join("cmdline")).ok()?;
            let args: Vec<String> = cmdline
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let of_run = args
                .iter()
                .any(|a| *a == dir || a.starts_with(&format!("{dir}/")));
            of_run
                .then(|| role_of(&args))
                .flatten()
                .map(|role| (role, pid))
        })
        .collect();
    found.sort();
    found
}

/// The role of an `unload` command line.
fn role_of(args: &[String]) -> Option<RoleKind> {
    let value = |flag: &str| {
        let at = args.iter().position(|a| a == flag)?;
        args.get(at + 1)
    };
    match args.get(1)?.as_str() {
        "train" => Some(RoleKind::Launcher),
        "replay" => Some(RoleKind::Replay),
        "learner" => Some(RoleKind::Learner),
        "bridge" => Some(RoleKind::Bridge),
        "actor" => Some(RoleKind::Actor(value("--id")?.parse().ok()?)),
        _ => None,
    }
}

/// Every file in `/dev/shm` and under the iceoryx2 directory (`/tmp/iceoryx2`), by
/// path: what a run must not leave behind (compare with the set before it).
pub fn ipc_files() -> BTreeSet<String> {
    let mut files = BTreeSet::new();
    collect_files(Path::new("/dev/shm"), &mut files);
    collect_files(Path::new("/tmp/iceoryx2"), &mut files);
    files
}

fn collect_files(dir: &Path, out: &mut BTreeSet<String>) {
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect_files(&path, out);
        } else {
            out.insert(path.to_string_lossy().into_owned());
        }
    }
}
