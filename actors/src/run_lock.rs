//! One run per output directory: `DIR/run.lock`, held with `flock` for as long as the
//! run (launcher or single-process) lives. A second run on the same directory is
//! refused with the holder's pid instead of overwriting its config, cleaning up its
//! shared memory or interleaving checkpoints. The kernel drops the lock when the
//! holder exits, kill -9 included, so a crashed run never leaves a stale lock.
//!
//! Every role that writes into a run directory joins it first ([`RunLock::join`]): a
//! role the launcher started shows the run's token (in its environment, written next
//! to the holder's pid in the lock file); a role started by hand takes the lock itself,
//! so it is refused while a run owns the directory, and a run is refused while it lives.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::Path;

use anyhow::{Context, bail};

/// The environment variable through which the launcher hands its roles the run's token.
pub const RUN_TOKEN_ENV: &str = "UNLOAD_RUN_TOKEN";

/// The held lock; dropping it (or exiting) releases it.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    token: String,
}

/// A role's right to write into a run directory.
#[derive(Debug)]
pub enum RunMembership {
    /// Started by hand: the role holds the directory's lock itself.
    Owner(RunLock),
    /// Started by the run that holds the lock.
    Member,
}

impl RunLock {
    /// Takes the lock of `dir` (which must exist), or says which process holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join("run.lock");
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        // SAFETY: flock on a file descriptor this function owns; no memory is shared.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            bail!(
                "{} is in use by another run (pid {}): stop it, or choose another --out",
                dir.display(),
                holder.split_whitespace().next().unwrap_or("unknown")
            );
        }
        // Unique per acquisition (not a secret: it tells a run's roles from strays).
        let since_epoch = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap_or_default();
        let token = format!("{:x}-{:x}", std::process::id(), since_epoch.as_nanos());
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| write!(file, "{} {token}", std::process::id()))
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Self { _file: file, token })
    }

    /// The token the holder's roles show (see [`RUN_TOKEN_ENV`]).
    pub fn token(&self) -> &str {
        &self.token
    }

    /// For a role about to write into `dir` (created if missing): with the run's token
    /// in [`RUN_TOKEN_ENV`] it is a member of the run holding the lock; without it, it
    /// takes the lock itself. Another run's token, or a held lock, is refused with the
    /// holder's pid.
    pub fn join(dir: &Path) -> anyhow::Result<RunMembership> {
        let Ok(token) = std::env::var(RUN_TOKEN_ENV) else {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            return Ok(RunMembership::Owner(Self::acquire(dir)?));
        };
        let holder = std::fs::read_to_string(dir.join("run.lock")).unwrap_or_default();
        let mut words = holder.split_whitespace();
        let pid = words.next().unwrap_or("none");
        anyhow::ensure!(
            words.next() == Some(token.as_str()),
            "{} belongs to another run (pid {pid}) than the one that started this role \
             ({RUN_TOKEN_ENV}): start roles through `unload train`, or unset {RUN_TOKEN_ENV}",
            dir.display()
        );
        Ok(RunMembership::Member)
    }

    /// [`Self::join`] for the run directory of `file`: its own directory, or the one
    /// above when that holds a run's lock (an actor's `DIR/actors/actor-N.json`).
    pub fn join_for_file(file: &Path) -> anyhow::Result<RunMembership> {
        let parent = file
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let dir = parent
            .ancestors()
            .take(2)
            .find(|d| d.join("run.lock").exists())
            .unwrap_or(parent);
        Self::join(dir)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_until_the_first_lets_go() {
        let dir = std::env::temp_dir().join(format!("unload-run-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = RunLock::acquire(&dir).unwrap();
        let error = format!("{:#}", RunLock::acquire(&dir).unwrap_err());
        assert!(
            error.contains(&format!("pid {}", std::process::id())),
            "{error}"
        );
        drop(first);
        RunLock::acquire(&dir).expect("free again once dropped");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
