//! What the launcher sees of a run: the roles' `/metrics` endpoints (listed in
//! `prometheus-targets.json` for Prometheus' `file_sd_configs`, and scraped for the
//! status line).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

use super::roles::RoleKind;

/// Writes `targets` (role -> address) as a Prometheus file_sd list, atomically.
pub fn write_targets(
    path: &Path,
    targets: &BTreeMap<String, (RoleKind, String)>,
) -> anyhow::Result<()> {
    let groups: Vec<serde_json::Value> = targets
        .values()
        .map(|(kind, addr)| {
            let mut labels = serde_json::json!({ "role": kind.label(), "job": "unload" });
            if let RoleKind::Actor(id) | RoleKind::RemoteActor(id) = kind {
                labels["actor"] = id.to_string().into();
            }
            serde_json::json!({ "targets": [addr], "labels": labels })
        })
        .collect();
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, serde_json::to_vec_pretty(&groups)?)
        .and_then(|()| std::fs::rename(&tmp, path))
        .with_context(|| format!("cannot write {}", path.display()))
}

/// GETs `http://addr/metrics` and returns the body (2 s timeout).
pub async fn scrape(addr: &str) -> anyhow::Result<String> {
    let fetch = async {
        let mut stream = tokio::net::TcpStream::connect(addr).await?;
        stream
            .write_all(format!("GET /metrics HTTP/1.0\r\nHost: {addr}\r\n\r\n").as_bytes())
            .await?;
        let mut response = Vec::new();
        stream.take(64 << 20).read_to_end(&mut response).await?;
        anyhow::Ok(String::from_utf8_lossy(&response).into_owned())
    };
    let response = tokio::time::timeout(Duration::from_secs(2), fetch)
        .await
        .context("metrics scrape timed out")??;
    let body = response
        .split_once("\r\n\r\n")
        .map(|(_, body)| body.to_string())
        .context("malformed HTTP response")?;
    Ok(body)
}

/// The sum of every sample of metric `name` (all label sets) in a text exposition.
pub fn metric_sum(body: &str, name: &str) -> Option<f64> {
    let mut found = None;
    for line in body.lines().filter(|l| !l.starts_with('#')) {
        let Some(rest) = line.strip_prefix(name) else {
            continue;
        };
        if !(rest.starts_with(' ') || rest.starts_with('{')) {
            continue;
        }
        if let Some(value) = rest.rsplit(' ').next().and_then(|v| v.parse::<f64>().ok()) {
            *found.get_or_insert(0.0) += value;
        }
    }
    found
}

/// The system's numbers at one moment, from the replay's and the learner's metrics.
#[derive(Clone, Copy, Debug, Default)]
pub struct Reading {
    /// Transitions inserted (env steps).
    pub inserts: f64,
    /// Transitions sampled.
    pub sampled: f64,
    /// Transitions stored.
    pub size: f64,
    /// Learner updates.
    pub updates: f64,
    /// Normalised picks of the last evaluation.
    pub eval_picks: Option<f64>,
}

impl Reading {
    /// Reads what `replay` and `learner` (metrics bodies, either may be missing) say.
    pub fn from_bodies(replay: Option<&str>, learner: Option<&str>, last: &Reading) -> Self {
        let r = |name| replay.and_then(|b| metric_sum(b, name));
        let l = |name| learner.and_then(|b| metric_sum(b, name));
        Self {
            inserts: r("replay_inserts_total").unwrap_or(last.inserts),
            sampled: r("replay_sampled_total").unwrap_or(last.sampled),
            size: r("replay_size").unwrap_or(last.size),
            updates: l("learner_updates_total").unwrap_or(last.updates),
            eval_picks: l("learner_eval_picks")
                .filter(|_| l("learner_env_steps").is_some_and(|s| s > 0.0))
                .or(last.eval_picks),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sums_a_metric_over_label_sets_and_ignores_prefixes() {
        let body = "# HELP x\nreplay_inserts_total 5\nreplay_inserts_total_other 9\n\
                    actor_env_steps_total{actor=\"0\"} 3\nactor_env_steps_total{actor=\"1\"} 4\n";
        assert_eq!(metric_sum(body, "replay_inserts_total"), Some(5.0));
        assert_eq!(metric_sum(body, "actor_env_steps_total"), Some(7.0));
        assert_eq!(metric_sum(body, "missing"), None);
    }

    #[test]
    fn targets_are_file_sd_groups_with_role_labels() {
        let dir = std::env::temp_dir().join(format!("unload-targets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("prometheus-targets.json");
        let mut targets = BTreeMap::new();
        targets.insert("replay".into(), (RoleKind::Replay, "127.0.0.1:1".into()));
        targets.insert("actor-2".into(), (RoleKind::Actor(2), "127.0.0.1:2".into()));
        write_targets(&path, &targets).unwrap();
        let groups: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        let groups = groups.as_array().unwrap();
        assert_eq!(groups.len(), 2);
        let actor = groups
            .iter()
            .find(|g| g["labels"]["role"] == "actor")
            .unwrap();
        assert_eq!(actor["labels"]["actor"], "2");
        assert_eq!(actor["targets"][0], "127.0.0.1:2");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
