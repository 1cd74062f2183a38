//! What the soak samples of each process of a run: resident memory, open
//! descriptors, threads; and how it signals them.

use unload_launcher::supervisor::RoleKind;

/// One process at one moment.
#[derive(Clone, Debug)]
pub struct ProcessSample {
    /// Its role.
    pub role: RoleKind,
    /// Its pid.
    pub pid: u32,
    /// Resident set size (MiB).
    pub rss_mib: f64,
    /// Open file descriptors.
    pub fds: usize,
    /// Threads.
    pub threads: usize,
}

/// What /proc says of `pid` now (None once it is gone).
pub fn sample(role: RoleKind, pid: u32) -> Option<ProcessSample> {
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

/// Sends `signal` ("KILL", "TERM") to `pid`.
pub fn signal(pid: u32, signal: &str) -> anyhow::Result<()> {
    let status = std::process::Command::new("kill")
        .args([format!("-{signal}"), pid.to_string()])
        .status()?;
    anyhow::ensure!(status.success(), "kill -{signal} {pid} failed");
    Ok(())
}
