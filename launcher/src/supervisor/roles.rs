//! One supervised role: the command line of each kind, and the task that runs it,
//! restarts it with backoff when it dies, and stops it with SIGTERM when told to.

use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

use std::io::PipeReader;

use tokio::process::{Child, Command};
use tokio::sync::{mpsc, watch};

use super::child_output::{Announced, copy_stderr, last_line};
use crate::start_failure::EXIT_START_FAILED;

/// Which role a process plays (told apart on its command line by
/// [`super::inspect::run_processes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum RoleKind {
    /// The prioritized replay service.
    Replay,
    /// The learner (with its evaluation).
    Learner,
    /// Actor `id`.
    Actor(u32),
    /// The Zenoh bridge for remote actors.
    Bridge,
    /// Remote actor `id`, seen by the bridge (listed with the roles' endpoints, never
    /// started).
    RemoteActor(u32),
    /// The launcher itself (listed with the roles' endpoints, never started).
    Launcher,
}

impl RoleKind {
    /// The `role` label (and log file stem).
    pub fn label(self) -> &'static str {
        match self {
            Self::Replay => "replay",
            Self::Learner => "learner",
            Self::Actor(_) => "actor",
            Self::Bridge => "bridge",
            Self::RemoteActor(_) => "remote-actor",
            Self::Launcher => "launcher",
        }
    }

    /// A name for logs: `replay`, `learner`, `actor-3`.
    pub fn name(self) -> String {
        match self {
            Self::Actor(id) => format!("actor-{id}"),
            Self::RemoteActor(id) => format!("remote-actor-{id}"),
            other => other.label().to_string(),
        }
    }
}

/// What a role task reports to the supervisor.
#[derive(Debug)]
pub enum Event {
    /// The role serves metrics at this address.
    Metrics(RoleKind, String),
    /// The role died unasked; it is being restarted after a backoff.
    Crashed(RoleKind, String),
    /// The role exited cleanly on its own; its last stdout line.
    Finished(RoleKind, String),
    /// The role's start-up failed on what a restart would read again
    /// ([`crate::start_failure`]); it is not restarted.
    CannotStart(RoleKind),
    /// The role was stopped as asked: its last stdout line (empty if none) and, if it
    /// did not exit cleanly (a final snapshot or checkpoint that could not be written),
    /// how it ended.
    Stopped(RoleKind, String, Option<String>),
}

/// How to start one role.
pub struct RoleSpec {
    /// Which role.
    pub kind: RoleKind,
    /// The `unload` binary.
    pub binary: PathBuf,
    /// Its arguments.
    pub args: Vec<String>,
    /// Where its stderr goes (appended across restarts).
    pub log: PathBuf,
    /// The run lock's token: the role shows it to join the run's directory.
    pub run_token: String,
}

impl RoleSpec {
    /// Starts the role: the process, and the read ends of its stdout and stderr
    /// (blocking pipes, read on threads by [`last_line`] and [`copy_stderr`]).
    fn spawn(&self) -> std::io::Result<(Child, PipeReader, PipeReader)> {
        let (stdout, stdout_end) = std::io::pipe()?;
        let (stderr, stderr_end) = std::io::pipe()?;
        let mut command = Command::new(&self.binary);
        command
            .args(&self.args)
            .env(crate::run_lock::RUN_TOKEN_ENV, &self.run_token)
            .stdin(Stdio::null())
            .stdout(stdout_end)
            .stderr(stderr_end)
            .kill_on_drop(true)
            // Its own process group: a terminal's Ctrl-C reaches only the launcher,
            // which stops the roles in order.
            .process_group(0);
        // SAFETY: prctl is async-signal-safe; it only sets this child's own
        // parent-death signal, so a launcher killed with -9 leaves no role behind.
        unsafe {
            command.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        // The write ends close here with `command`: the pipes end with the child.
        Ok((command.spawn()?, stdout, stderr))
    }
}

/// Runs `spec` until `stop` turns true: restarts it after `backoff` (doubling to 10 s)
/// whenever it dies, reports through `events`. A role that exits 0 on its own is
/// finished (not restarted) unless `restart_clean_exit` says otherwise.
pub async fn supervise(
    spec: RoleSpec,
    events: mpsc::UnboundedSender<Event>,
    mut stop: watch::Receiver<bool>,
    restart_clean_exit: impl Fn(&str) -> bool,
) {
    let mut backoff = Duration::from_millis(250);
    loop {
        if *stop.borrow() {
            let _ = events.send(Event::Stopped(spec.kind, String::new(), None));
            return;
        }
        let (mut child, stdout, stderr) = match spec.spawn() {
            Ok(started) => started,
            Err(e) => {
                let _ = events.send(Event::Crashed(spec.kind, format!("cannot start: {e}")));
                if sleep_or_stop(backoff, &mut stop).await {
                    continue;
                }
                backoff = (backoff * 2).min(Duration::from_secs(10));
                continue;
            }
        };
        let started = tokio::time::Instant::now();
        let summary = tokio::task::spawn_blocking(move || last_line(stdout));
        let log = tokio::task::spawn_blocking({
            let (path, kind, events) = (spec.log.clone(), spec.kind, events.clone());
            move || {
                let report = |endpoint: Announced<'_>| {
                    let event = match endpoint {
                        Announced::Own(addr) => Event::Metrics(kind, addr.to_string()),
                        Announced::RemoteActor(id, addr) => {
                            Event::Metrics(RoleKind::RemoteActor(id), addr.to_string())
                        }
                    };
                    let _ = events.send(event);
                };
                let file = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&path);
                match file {
                    Ok(mut file) => copy_stderr(stderr, &mut file, report),
                    Err(_) => copy_stderr(stderr, &mut std::io::sink(), report),
                }
            }
        });
        let asked = tokio::select! {
            _ = child.wait() => false,
            _ = stopped(&mut stop) => true,
        };
        let status = if asked {
            terminate(&mut child).await
        } else {
            child.wait().await
        };
        let line = summary.await.unwrap_or_default();
        let _ = log.await;
        if status
            .as_ref()
            .is_ok_and(|s| s.code() == Some(i32::from(EXIT_START_FAILED)))
            && !asked
        {
            let _ = events.send(Event::CannotStart(spec.kind));
            // Still ends with `Stopped`, as every role does, once the run stops.
            stopped(&mut stop).await;
            let _ = events.send(Event::Stopped(spec.kind, String::new(), None));
            return;
        }
        if asked {
            // Killed by the SIGTERM itself: it had not installed its handler yet, so
            // it had loaded nothing it could have saved.
            let failure = describe(&status).filter(|_| !died_of(&status, libc::SIGTERM));
            let _ = events.send(Event::Stopped(spec.kind, line, failure));
            return;
        }
        let status = describe(&status);
        if status.is_none() && !restart_clean_exit(&line) {
            let _ = events.send(Event::Finished(spec.kind, line));
            return;
        }
        let why = status.unwrap_or_else(|| "exited before its work was done".into());
        let _ = events.send(Event::Crashed(spec.kind, why));
        if started.elapsed() > Duration::from_secs(60) {
            backoff = Duration::from_millis(250);
        }
        sleep_or_stop(backoff, &mut stop).await;
        backoff = (backoff * 2).min(Duration::from_secs(10));
    }
}

/// Returns when `stop` turns true (or its sender is gone).
async fn stopped(stop: &mut watch::Receiver<bool>) {
    let _ = stop.wait_for(|stop| *stop).await;
}

/// Sleeps `duration`; returns early (true) when `stop` turns true.
async fn sleep_or_stop(duration: Duration, stop: &mut watch::Receiver<bool>) -> bool {
    tokio::select! {
        _ = tokio::time::sleep(duration) => false,
        _ = stopped(stop) => true,
    }
}

/// SIGTERM, then SIGKILL if the role has not exited within 60 s (a learner writes a
/// checkpoint and the replay a snapshot on SIGTERM: that takes seconds, not minutes).
async fn terminate(child: &mut Child) -> std::io::Result<ExitStatus> {
    if let Some(pid) = child.id() {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(pid as libc::pid_t, libc::SIGTERM);
        }
    }
    match tokio::time::timeout(Duration::from_secs(60), child.wait()).await {
        Ok(status) => status,
        Err(_) => {
            child.kill().await?;
            child.wait().await
        }
    }
}

/// Whether the process was killed by `signal`.
fn died_of(status: &std::io::Result<ExitStatus>, signal: i32) -> bool {
    use std::os::unix::process::ExitStatusExt;
    status.as_ref().is_ok_and(|s| s.signal() == Some(signal))
}

/// `None` for a clean exit, else what happened.
fn describe(status: &std::io::Result<ExitStatus>) -> Option<String> {
    use std::os::unix::process::ExitStatusExt;
    match status {
        Ok(s) if s.success() => None,
        Ok(s) => Some(match (s.code(), s.signal()) {
            (Some(code), _) => format!("exited with code {code}"),
            (None, Some(signal)) => format!("killed by signal {signal}"),
            _ => "ended".into(),
        }),
        Err(e) => Some(format!("cannot be waited for: {e}")),
    }
}

/// The last `lines` lines of a role's log, for an error message.
pub fn log_tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}
