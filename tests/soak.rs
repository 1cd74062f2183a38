//! `unload soak` for 3 minutes: real processes, kill -9 of a random role every 20-40 s,
//! and the soak's own checks (flat memory and descriptors after a minute, no IPC file
//! left, counters that agree, a clean stop).

use std::process::Command;

#[test]
#[ignore = "slow tier (scripts/test.sh --slow): a 3-minute soak"]
fn a_three_minute_soak_survives_its_kills_and_passes_its_checks() {
    let out = std::env::temp_dir().join(format!("unload-soak-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_unload"))
        .args([
            "soak",
            "--minutes",
            "3",
            "--kill-min-s",
            "20",
            "--kill-max-s",
            "40",
        ])
        .args(["--warmup-s", "60", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("soak.json"))
            .unwrap_or_else(|e| panic!("no soak.json ({e}): {stderr}")),
    )
    .unwrap();
    assert!(
        run.status.success(),
        "the soak failed: {report:#}\n{stderr}"
    );
    assert_eq!(report["met"], true, "{report:#}");
    let kills = report["kills"].as_array().unwrap();
    assert!(
        kills.len() >= 4,
        "only {} kills in 3 minutes: {report:#}",
        kills.len()
    );
    let mut killed: Vec<&str> = kills.iter().map(|k| k["role"].as_str().unwrap()).collect();
    killed.sort();
    killed.dedup();
    assert!(
        killed.len() >= kills.len().min(5),
        "the kills go round the roles: {killed:?} in {} kills",
        kills.len()
    );
    let restarts = &report["faulted"]["restarts"];
    let restarted: u64 = ["replay", "learner", "actor", "bridge"]
        .iter()
        .map(|r| restarts[r].as_u64().unwrap())
        .sum();
    assert_eq!(
        restarted,
        kills.len() as u64,
        "every kill is one restart: {report:#}"
    );
    let roles = report["checks"]["memory_and_descriptors_flat"]["roles"]
        .as_array()
        .unwrap();
    assert!(roles.len() >= 5, "every role sampled: {report:#}");
    let csv = std::fs::read_to_string(out.join("soak.csv")).unwrap();
    assert!(csv.lines().count() > 50, "{csv}");
    assert!(std::fs::metadata(out.join("soak.png")).unwrap().len() > 10_000);
    std::fs::remove_dir_all(&out).unwrap();
}
