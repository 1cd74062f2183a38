//! `unload sim`, `unload scenes` and `unload bench sim` from the command line: output and
//! bad input.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn unload(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_unload"))
        .args(args)
        .output()
        .expect("the unload binary runs")
}

/// Runs `unload sim --actions PATH` with the further arguments `rest`.
fn sim_actions(path: &Path, rest: &[&str]) -> Output {
    let mut args = vec!["sim", "--actions", path.to_str().unwrap()];
    args.extend_from_slice(rest);
    unload(&args)
}

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("unload-sim-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Fails with the stderr unless the command succeeded.
fn assert_success(output: &Output) {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Fails unless `value` has every key.
fn assert_keys(value: &serde_json::Value, keys: &[&str]) {
    for key in keys {
        assert!(value.get(key).is_some(), "missing {key}: {value}");
    }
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
    assert_success(&output);
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 1);
    let summary = &lines[0];
    assert_keys(
        summary,
        &[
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
        ],
    );
    assert!(summary["picks"].as_u64().unwrap() >= 41, "{summary}");
}

#[test]
fn recorded_actions_print_each_step_and_the_summary() {
    // Floor pixels (bottom-left corner) are outside W_I: each removes the top parcel.
    let actions: Vec<String> = (0..42).map(|_| "[0, 63]".to_string()).collect();
    let path = temp_file("floor.json", &format!("[\n{}\n]\n", actions.join(",\n")));
    let output = sim_actions(&path, &["--seed", "1", "--json"]);
    assert_success(&output);
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 43, "42 steps and the summary");
    let first = &lines[0];
    assert_keys(
        first,
        &[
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
            "grasped_other",
            "arm_contacts",
            "arm_below_floor",
        ],
    );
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
        let output = sim_actions(&path, &["--seed", "0", "--json"]);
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
    let output = sim_actions(&path, &["--save-frames", dir.to_str().unwrap()]);
    assert_success(&output);
    assert!(dir.join("episode000_full.png").is_file());
    assert!(dir.join("episode000_obs000.png").is_file());
    assert!(dir.join("episode000_obs042.png").is_file());
    assert!(dir.join("episode000.gif").is_file());
}

#[test]
fn bench_sim_prints_one_json_object_per_family_against_paper() {
    let output = unload(&[
        "bench",
        "sim",
        "--json",
        "--episodes",
        "1",
        "--scene",
        "mixed",
    ]);
    assert_success(&output);
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 1);
    for family in ["paper", "mixed"] {
        let report = &lines[0][family];
        for key in [
            "decisions_per_s",
            "picks_per_episode",
            "physics_ms",
            "physics_steps",
            "render_ms",
            "ik_ms",
            "cases_per_hour",
            "random_vs_paper",
        ] {
            assert!(
                report[key].as_f64().is_some(),
                "{family}: missing {key}: {report}"
            );
        }
        let random = &report["random_in_workspace"];
        assert!(
            random["decisions_per_s"].as_f64().is_some_and(|r| r > 0.0),
            "{random}"
        );
        // Every pick steps the physics (the grasp, the pull, the settling).
        for r in [report, random] {
            let steps = r["physics_steps"].as_f64();
            assert!(steps.is_some_and(|s| s >= 10.0), "{family}: {r}");
        }
    }
    assert_eq!(lines[0]["paper"]["random_vs_paper"].as_f64(), Some(1.0));
}

#[test]
fn scene_families_run_from_the_command_line_and_unknown_ones_are_refused() {
    let output = unload(&[
        "sim",
        "--scene",
        "messy",
        "--policy",
        "heuristic",
        "--seed",
        "2",
        "--json",
    ]);
    assert_success(&output);
    let summary = &json_lines(&output)[0];
    assert_eq!(summary["family"], "messy", "{summary}");
    let parcels = summary["parcels"].as_u64().unwrap();
    assert!(
        parcels > 0 && summary["steps"].as_u64().unwrap() <= parcels,
        "{summary}"
    );

    let output = unload(&["sim", "--scene", "tidy"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("'tidy'") && stderr.contains("possible values: paper, mixed, messy, blend"),
        "{stderr}"
    );
}

#[test]
fn reach_map_writes_a_png_and_counts() {
    let dir = std::env::temp_dir().join(format!("unload-sim-cli-reach-{}", std::process::id()));
    let output = unload(&[
        "sim",
        "--reach-map",
        dir.to_str().unwrap(),
        "--seed",
        "3",
        "--json",
    ]);
    assert_success(&output);
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 1);
    let faces = lines[0]["face_pixels"].as_u64().unwrap();
    let pickable = lines[0]["pickable"].as_u64().unwrap();
    assert!(faces > 2000 && pickable * 100 >= faces * 98, "{}", lines[0]);
    assert!(dir.join("reach_seed3.png").is_file());
}

/// `unload generalize` of `baselines` on one episode of the paper and mixed walls, into
/// a fresh directory `name`: its cells and its CSV.
fn generalize(name: &str, baselines: &str) -> (Vec<serde_json::Value>, String, PathBuf) {
    let dir = std::env::temp_dir().join(format!("unload-{name}-{}", std::process::id()));
    let output = unload(&[
        "generalize",
        "--scenes",
        "paper,mixed",
        "--baselines",
        baselines,
        "--episodes",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_success(&output);
    let cells = json_lines(&output)[0].as_array().unwrap().clone();
    let csv = std::fs::read_to_string(dir.join("generalization.csv")).unwrap();
    (cells, csv, dir)
}

#[test]
fn generalize_writes_the_baselines_table_and_plot() {
    let (cells, csv, dir) = generalize("generalize", "scripted,heuristic,random-safe");
    // Three baselines on each of the two families, no checkpoint.
    assert_eq!(cells.len(), 6, "{cells:?}");
    let scripted_paper = cells
        .iter()
        .find(|c| c["policy"] == "scripted (privileged)" && c["eval_scene"] == "paper")
        .unwrap();
    assert_eq!(
        scripted_paper["picks"].as_f64(),
        Some(1.0),
        "{scripted_paper}"
    );
    assert_eq!(csv.lines().count(), 7, "{csv}");
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .starts_with("\"scripted (privileged)\",,paper,"),
        "{csv}"
    );
    assert!(dir.join("generalization.png").is_file());
    // One episode: its IQM is its rate, and so is every resample.
    assert_eq!(
        scripted_paper["iqm"].as_f64(),
        Some(1.0),
        "{scripted_paper}"
    );
    assert_eq!(scripted_paper["iqm_ci"], serde_json::json!([1.0, 1.0]));
    // The scripted paper episode picks all 42 cubes in about 575 s of simulated time.
    let cases = scripted_paper["cases_per_hour"].as_f64().unwrap();
    assert!((250.0..270.0).contains(&cases), "{scripted_paper}");
    let error = unload(&["generalize", "--baselines", "nobody"]);
    assert!(!error.status.success());
    let stderr = String::from_utf8_lossy(&error.stderr);
    assert!(
        stderr.contains("scripted") && stderr.contains("random-safe"),
        "{stderr}"
    );
}

#[test]
#[ignore = "slow tier (scripts/test.sh --slow): the oracle's search on two walls"]
fn the_oracle_sits_at_or_above_every_baseline_on_both_walls() {
    let (cells, _, _) = generalize("generalize-oracle", "scripted,oracle,heuristic,random-safe");
    assert_eq!(cells.len(), 8, "{cells:?}");
    for c in &cells {
        let oracle = cells
            .iter()
            .find(|o| {
                o["policy"] == "oracle (privileged search)" && o["eval_scene"] == c["eval_scene"]
            })
            .unwrap();
        assert!(
            oracle["picks"].as_f64() >= c["picks"].as_f64(),
            "{oracle} below {c}"
        );
    }
}

#[test]
fn every_role_refuses_an_unknown_scene_family_at_config_load() {
    let config = temp_file(
        "bad-scene.toml",
        "extends = \"quick\"\n[env]\nscene = \"tidy\"\n",
    );
    let config = config.to_str().unwrap();
    let out = std::env::temp_dir().join(format!("unload-bad-scene-{}", std::process::id()));
    let out = out.to_str().unwrap();
    for args in [
        vec!["train", "--config", config, "--out", out],
        vec!["replay", "--train-config", config],
        vec!["actor", "--config", config],
        vec!["learner", "--config", config, "--out", out],
    ] {
        let output = unload(&args);
        assert!(!output.status.success(), "{args:?} accepted the config");
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            stderr.contains("env.scene") && stderr.contains("tidy"),
            "{args:?}: {stderr}"
        );
    }
}

#[test]
fn scenes_prints_one_census_per_family_and_refuses_unknown_ones() {
    let output = unload(&["scenes", "--scene", "paper,mixed", "--seeds", "3"]);
    assert_success(&output);
    let lines = json_lines(&output);
    assert_eq!(lines.len(), 2, "{lines:?}");
    for (line, family) in lines.iter().zip(["paper", "mixed"]) {
        assert_keys(
            line,
            &["generated", "lost", "worst_share", "over_bar", "retry_rate"],
        );
        assert_eq!(line["family"], family, "{line}");
        assert_eq!(line["seeds"], 3, "{line}");
    }
    assert_eq!(lines[0]["generated"], 3 * 42, "{}", lines[0]);
    let output = unload(&["scenes", "--scene", "tidy"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("paper, mixed, messy, blend"), "{stderr}");
}

#[test]
fn endless_huge_and_long_lined_configs_are_refused_with_a_short_error() {
    let out = std::env::temp_dir().join(format!("unload-huge-config-{}", std::process::id()));
    let out = out.to_str().unwrap();
    // Under the size bound, but one bad line of 500 KB: the error quotes a bounded part.
    let long_line = temp_file("long-line.toml", &format!("x = \"{}", "a".repeat(500_000)));
    let huge = temp_file("huge.toml", &"# padding\n".repeat(200_000));
    // Valid TOML whose 500 KB value the reader refuses, quoting it.
    let long_value = temp_file(
        "long-value.toml",
        &format!("[env]\nscene = \"{}\"\n", "a".repeat(500_000)),
    );
    for (config, expected) in [
        ("/dev/zero", "larger than 1024 KiB"),
        (huge.to_str().unwrap(), "larger than 1024 KiB"),
        (long_line.to_str().unwrap(), "more characters not shown"),
    ] {
        for args in [
            vec!["train", "--config", config, "--out", out],
            vec!["replay", "--config", config],
        ] {
            let output = unload(&args);
            assert!(!output.status.success(), "{args:?}");
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(
                stderr.len() < 10_000,
                "{args:?}: {} bytes of stderr",
                stderr.len()
            );
            assert!(stderr.contains(expected), "{args:?}: {stderr}");
        }
    }
    let output = unload(&[
        "train",
        "--config",
        long_value.to_str().unwrap(),
        "--out",
        out,
    ]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.len() < 10_000, "{} bytes of stderr", stderr.len());
    assert!(stderr.contains("more characters not shown"), "{stderr}");
}

#[test]
fn eval_of_no_episodes_is_refused_before_the_checkpoint_is_opened() {
    let output = unload(&["eval", "--checkpoint", "/nonexistent", "--episodes", "0"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("--episodes must be at least 1"), "{stderr}");
}
