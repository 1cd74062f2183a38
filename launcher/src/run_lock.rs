//! One run per output directory: `DIR/run.lock`, held with `flock` for as long as the
//! run (launcher or single-process) lives. A second run on the same directory is
//! refused with the holder's pid instead of overwriting its config, cleaning up its
//! shared memory or interleaving checkpoints. The kernel drops the lock when the
//! holder exits, kill -9 included, so a crashed run never leaves a stale lock.
//!
//! Every role that writes into a run directory joins it first ([`RunLock::join`]): a
//! role the launcher started shows the run's token (in its environment, written next
//! to the holder's pid in the lock file); a learner started by hand takes the lock
//! itself (so a run is refused while it lives), a replay or an actor started by hand
//! checks that no run holds it ([`RunLock::join_for_file`]): both are refused while a
//! run owns the directory.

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
    /// A file outside any live run's directory (a standalone actor's state, say).
    Outside,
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

    /// For a role about to write `file`: the run directory is its own directory, or the
    /// one above, that holds a `run.lock` (an actor's `DIR/actors/actor-N.json`). With
    /// the run's token it joins as in [`Self::join`]; without, it is refused while a run
    /// holds that lock, and otherwise writes outside any run (holding nothing, so that
    /// standalone actors can keep their state files side by side).
    pub fn join_for_file(file: &Path) -> anyhow::Result<RunMembership> {
        let parent = file
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let run = parent
            .ancestors()
            .take(2)
            .find(|d| d.join("run.lock").exists());
        match (run, std::env::var_os(RUN_TOKEN_ENV)) {
            (Some(dir), Some(_)) => Self::join(dir),
            // Taken and let go at once: only that no run holds it counts.
            (Some(dir), None) => Self::acquire(dir).map(|_| RunMembership::Outside),
            (None, _) => Ok(RunMembership::Outside),
        }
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

    #[test]
    fn files_outside_a_live_run_are_written_side_by_side_and_inside_one_refused() {
        let dir = std::env::temp_dir().join(format!("unload-run-files-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("actors")).unwrap();
        // Both held at once, as two standalone actors would.
        let side_by_side: Vec<_> = ["a.json", "b.json"]
            .map(|name| RunLock::join_for_file(&dir.join(name)).unwrap())
            .into_iter()
            .collect();
        for joined in &side_by_side {
            assert!(matches!(joined, RunMembership::Outside), "{joined:?}");
        }
        let run = RunLock::acquire(&dir).unwrap();
        let error = RunLock::join_for_file(&dir.join("actors/actor-9.json")).unwrap_err();
        let error = format!("{error:#}");
        assert!(
            error.contains(&format!("pid {}", std::process::id())),
            "{error}"
        );
        drop(run);
        let joined = RunLock::join_for_file(&dir.join("actors/actor-9.json")).unwrap();
        assert!(matches!(joined, RunMembership::Outside), "{joined:?}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
