//! `unload sim` and `unload bench sim` from the command line: output and bad input.

use std::path::PathBuf;
use std::process::{Command, Output};

fn unload(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unload"))
        .args(args)
        .output()
        .expect("the unload binary runs")
}

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("unload-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn json_lines(output: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

#[test]
fn scripted_episode_prints_a_json_summary() {
    let output = unload(&[
        "sim",
        "--policy",
        "scripted",
        "--episodes",
        "1",
        "--seed",
        "3",
        "--json",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 1);
    let summary = &lines[0];
    for key in [
        "episode",
        "seed",
        "picks",
        "out_of_workspace",
        "fallen",
        "disturbed",
        "steps",
        "return",
        "wall_s",
        "decisions_per_s",
    ] {
        assert!(summary.get(key).is_some(), "missing {key}: {summary}");
    }
    assert!(summary["picks"].as_u64().unwrap() >= 41, "{summary}");
}

#[test]
fn recorded_actions_print_each_step_and_the_summary() {
    // Floor pixels (bottom-left corner) are outside W_I: each removes the top parcel.
    let actions: Vec<String> = (0..42).map(|_| "[0, 63]".to_string()).collect();
    let path = temp_file("floor.json", &format!("[\n{}\n]\n", actions.join(",\n")));
    let output = unload(&[
        "sim",
        "--actions",
        path.to_str().unwrap(),
        "--seed",
        "1",
        "--json",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 43, "42 steps and the summary");
    let first = &lines[0];
    for key in [
        "t",
        "action",
        "pick_point",
        "in_workspace",
        "success",
        "reward",
        "removed",
        "remaining",
        "disturbed",
        "fallen_out",
    ] {
        assert!(first.get(key).is_some(), "missing {key}: {first}");
    }
    assert_eq!(first["in_workspace"], false);
    assert_eq!(first["remaining"], 41);
    assert_eq!(lines[42]["out_of_workspace"], 42);
}

#[test]
fn bad_action_files_are_clear_errors() {
    let cases = [
        ("range.json", "[\n  [1, 2],\n  [64, 0]\n]", "line 3"),
        ("shape.json", "[[1, 2], [3]]", "action 1"),
        ("syntax.json", "[[1, 2],\n [3, 4]", "line"),
        ("few.json", "[[0, 63], [0, 63]]", "too few actions"),
    ];
    for (name, text, expected) in cases {
        let path = temp_file(name, text);
        let output = unload(&[
            "sim",
            "--actions",
            path.to_str().unwrap(),
            "--seed",
            "0",
            "--json",
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{name} was accepted");
        assert!(stderr.contains(expected), "{name}: {stderr}");
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    }
    let output = unload(&["sim", "--actions", "/nonexistent/actions.json", "--json"]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("/nonexistent/actions.json"));
}

#[test]
fn save_frames_writes_pngs_and_a_gif() {
    let dir = std::env::temp_dir().join(format!("unload-sim-frames-{}", std::process::id()));
    let actions: Vec<&str> = vec!["[0, 63]"; 42];
    let path = temp_file("frames.json", &format!("[{}]", actions.join(",")));
    let output = unload(&[
        "sim",
        "--actions",
        path.to_str().unwrap(),
        "--save-frames",
        dir.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(dir.join("episode000_full.png").is_file());
    assert!(dir.join("episode000_obs000.png").is_file());
    assert!(dir.join("episode000_obs042.png").is_file());
    assert!(dir.join("episode000.gif").is_file());
}

#[test]
fn bench_sim_prints_one_json_object() {
    let output = unload(&["bench", "sim", "--json", "--episodes", "1"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 1);
    for key in [
        "decisions_per_s",
        "picks_per_episode",
        "physics_ms",
        "render_ms",
        "ik_ms",
    ] {
        assert!(
            lines[0][key].as_f64().is_some(),
            "missing {key}: {}",
            lines[0]
        );
    }
}
