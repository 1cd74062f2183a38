//! What the cross-crate tests share: configs, run directories, polling with a deadline,
//! and the metrics of a run's roles. Each test binary uses only some of it.
#![allow(dead_code)]

pub mod remote;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use unload_launcher::supervisor::metric_sum;
use unload_launcher::training_config::TrainConfig;

/// The quick preset shrunk so a whole multi-process run takes seconds: width / 8,
/// batch 8 (one batch per env step), a small replay warm-up and random phase, short
/// evaluations.
pub fn small_quick() -> TrainConfig {
    let mut config = TrainConfig::preset("quick").unwrap();
    config.learner.network.width_divisor = 8;
    config.learner.batch_size = 8;
    let limiter = &mut config.replay.rate_limiter;
    limiter.samples_per_insert = 8.0;
    limiter.tolerance = 400.0;
    limiter.min_size = 40;
    config.schedule.random_steps = 40;
    config.schedule.eval_every_episodes = 2;
    config.schedule.eval_episodes = 1;
    config.validate().unwrap();
    config
}

/// For tests of the plumbing, not of learning: a quarter of an update per env step (on 2
/// cores the learner, at about 4 updates a second, otherwise sets a run's pace).
pub fn few_updates(config: &mut TrainConfig) {
    config.schedule.updates_per_env_step = 0.25;
    config.replay.rate_limiter.samples_per_insert = 0.25 * config.learner.batch_size as f64;
}

/// [`small_quick`] with `change` applied, as TOML.
pub fn small_quick_config(change: impl FnOnce(&mut TrainConfig)) -> String {
    let mut config = small_quick();
    change(&mut config);
    config.validate().unwrap();
    config.to_toml().unwrap()
}

/// An empty directory `unload-{name}-{pid}` in the temporary directory, by its
/// canonical path (what the run's processes see).
pub fn fresh_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("unload-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::canonicalize(dir).unwrap()
}

/// Polls `ready` every 100 ms until it gives a value; after `limit`, panics with
/// `what` and what `show` says (logs, say).
pub fn wait_for_or_show<T>(
    limit: Duration,
    what: &str,
    show: impl Fn() -> String,
    mut ready: impl FnMut() -> Option<T>,
) -> T {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(value) = ready() {
            return value;
        }
        if Instant::now() > deadline {
            panic!("timed out waiting for {what}\n{}", show());
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// [`wait_for_or_show`] with nothing more to show.
pub fn wait_for<T>(limit: Duration, what: &str, ready: impl FnMut() -> Option<T>) -> T {
    wait_for_or_show(limit, what, String::new, ready)
}

/// The body of an HTTP/1.0 GET of `path` on `addr`.
pub fn http_get(addr: &str, path: &str) -> std::io::Result<String> {
    let mut stream = TcpStream::connect(addr)?;
    stream.set_read_timeout(Some(Duration::from_secs(5)))?;
    write!(stream, "GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n")?;
    let mut response = String::new();
    stream.read_to_string(&mut response)?;
    Ok(response
        .split_once("\r\n\r\n")
        .map_or(String::new(), |(_, body)| body.to_string()))
}

/// Every endpoint in the `prometheus-targets.json` of the run directory `run`: (role,
/// address), the role named as the launcher names it (`replay`, `actor-1`,
/// `remote-actor-100`).
pub fn targets(run: &Path) -> Vec<(String, String)> {
    let Ok(bytes) = std::fs::read(run.join("prometheus-targets.json")) else {
        return Vec::new();
    };
    let groups: serde_json::Value = serde_json::from_slice(&bytes).unwrap_or_default();
    let Some(groups) = groups.as_array() else {
        return Vec::new();
    };
    groups
        .iter()
        .map(|g| {
            let role = g["labels"]["role"].as_str().unwrap_or_default();
            let role = match g["labels"]["actor"].as_str() {
                Some(id) => format!("{role}-{id}"),
                None => role.to_string(),
            };
            let addr = g["targets"][0].as_str().unwrap_or_default().to_string();
            (role, addr)
        })
        .collect()
}

/// The address of `role` in the run directory `run`'s targets.
pub fn target(run: &Path, role: &str) -> Option<String> {
    targets(run)
        .into_iter()
        .find_map(|(r, addr)| (r == role).then_some(addr))
}

/// Metric `name` of `role` in the run directory `run` (summed over its label sets),
/// if the role answers.
pub fn metric(run: &Path, role: &str, name: &str) -> Option<f64> {
    let body = http_get(&target(run, role)?, "/metrics").ok()?;
    metric_sum(&body, name)
}
