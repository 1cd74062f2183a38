//! The processes of a run, found in /proc by the run directory on their command line,
//! and what the soak samples of each: resident memory, open descriptors, threads.

use std::path::Path;

/// A role the soak can tell apart (and kill).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// The launcher (`unload train`).
    Launcher,
    /// The replay service.
    Replay,
    /// The learner.
    Learner,
    /// Actor `id`.
    Actor(u32),
    /// The Zenoh bridge.
    Bridge,
}

impl Role {
    /// `launcher`, `replay`, `learner`, `actor-0`, `bridge`.
    pub fn name(self) -> String {
        match self {
            Self::Launcher => "launcher".into(),
            Self::Replay => "replay".into(),
            Self::Learner => "learner".into(),
            Self::Actor(id) => format!("actor-{id}"),
            Self::Bridge => "bridge".into(),
        }
    }
}

/// One process at one moment.
#[derive(Clone, Debug)]
pub struct ProcessSample {
    /// Its role.
    pub role: Role,
    /// Its pid.
    pub pid: u32,
    /// Resident set size (MiB).
    pub rss_mib: f64,
    /// Open file descriptors.
    pub fds: usize,
    /// Threads.
    pub threads: usize,
}

/// The live (not zombie) processes of the run in `dir` (absolute), by role.
pub fn run_processes(dir: &Path) -> Vec<(Role, u32)> {
    let dir = dir.to_string_lossy();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    let mut found: Vec<(Role, u32)> = entries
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
fn role_of(args: &[String]) -> Option<Role> {
    let value = |flag: &str| {
        let at = args.iter().position(|a| a == flag)?;
        args.get(at + 1)
    };
    match args.get(1)?.as_str() {
        "train" => Some(Role::Launcher),
        "replay" => Some(Role::Replay),
        "learner" => Some(Role::Learner),
        "bridge" => Some(Role::Bridge),
        "actor" => Some(Role::Actor(value("--id")?.parse().ok()?)),
        _ => None,
    }
}

/// What /proc says of `pid` now (None once it is gone).
pub fn sample(role: Role, pid: u32) -> Option<ProcessSample> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(name))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count();
    Some(ProcessSample {
        role,
        pid,
        rss_mib: field("VmRSS:")? / 1024.0,
        fds,
        threads: field("Threads:")? as usize,
    })
}

/// The files in `/dev/shm` and under the iceoryx2 directory (`/tmp/iceoryx2`).
pub fn ipc_files() -> (Vec<String>, Vec<String>) {
    let shm = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    let mut iceoryx2 = Vec::new();
    collect_files(Path::new("/tmp/iceoryx2"), &mut iceoryx2);
    (shm, iceoryx2)
}

fn collect_files(dir: &Path, out: &mut Vec<String>) {
    for entry in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect_files(&path, out);
        } else {
            out.push(path.to_string_lossy().into_owned());
        }
    }
}

/// Sends `signal` ("KILL", "TERM") to `pid`.
pub fn signal(pid: u32, signal: &str) -> anyhow::Result<()> {
    let status = std::process::Command::new("kill")
        .args([format!("-{signal}"), pid.to_string()])
        .status()?;
    anyhow::ensure!(status.success(), "kill -{signal} {pid} failed");
    Ok(())
}
