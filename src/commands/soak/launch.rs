//! One `unload train` launcher the soak starts, watches and stops.

use super::Args;
use super::processes::signal;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Longest wait for a launcher to stop after SIGTERM (it stops its roles, which write
/// their final snapshot and checkpoint).
const STOP_WAIT: Duration = Duration::from_secs(300);

/// A running `unload train --actors 2`, stopped with SIGTERM when dropped.
pub struct Launch {
    /// Its run directory.
    pub dir: PathBuf,
    child: Child,
    stdout: PathBuf,
}

impl Launch {
    /// Starts `unload train --actors 2 --config CONFIG --out DIR --json` with a Zenoh
    /// bridge on a free loopback port; stdout and stderr go to DIR.out and DIR.err.
    pub fn start(dir: &Path, config: &Path, args: &Args) -> anyhow::Result<Self> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let stdout = dir.with_extension("out");
        let stderr = dir.with_extension("err");
        let child = Command::new(std::env::current_exe()?)
            .args(["train", "--actors", "2", "--json", "--config"])
            .arg(config)
            .args([
                "--steps",
                &args.steps.to_string(),
                "--seed",
                &args.seed.to_string(),
            ])
            .arg("--out")
            .arg(dir)
            .args(["--zenoh-listen", &format!("tcp/127.0.0.1:{port}")])
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout)?)
            .stderr(std::fs::File::create(&stderr)?)
            .spawn()
            .context("cannot start unload train")?;
        Ok(Self {
            dir: dir.to_path_buf(),
            child,
            stdout,
        })
    }

    /// Whether the launcher still runs.
    pub fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Stops the launcher with SIGTERM (if it still runs) and returns its JSON summary.
    pub fn stop(&mut self) -> anyhow::Result<serde_json::Value> {
        if self.running() {
            signal(self.child.id(), "TERM")?;
        }
        let deadline = Instant::now() + STOP_WAIT;
        while self.running() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(200));
        }
        anyhow::ensure!(
            !self.running(),
            "the launcher of {} did not stop within {} s of SIGTERM",
            self.dir.display(),
            STOP_WAIT.as_secs()
        );
        let text = std::fs::read_to_string(&self.stdout)?;
        let last = text
            .lines()
            .rev()
            .find(|l| l.starts_with('{'))
            .with_context(|| {
                format!(
                    "the launcher of {} printed no summary (see {})",
                    self.dir.display(),
                    self.dir.with_extension("err").display()
                )
            })?;
        serde_json::from_str(last).context("the launcher's summary is not JSON")
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if self.running() {
            let _ = signal(self.child.id(), "TERM");
            let _ = self.child.wait();
        }
    }
}
