//! A test-sized single-process training run on the real simulator: it completes,
//! writes its metrics and curves, and `--resume` continues from the checkpoint; in the
//! slow tier, its Q map ranks successful picks above failed ones (only updates give that).

use unload_actors::evaluation::evaluate;
use unload_actors::evaluator::evaluation_seeds;
use unload_launcher::builder::{RunOptions, train_single_process};
use unload_launcher::training_config::TrainConfig;
use unload_learner::Learner;
use unload_learner::learning_loop::TrainSummary;
use unload_sim::policy::{Policy, RandomPolicy, SafeRandomPolicy};
use unload_sim::{EnvConfig, UnloadEnv};

mod common;

/// Two training runs at once share 2 cores with two libtorch thread pools and take twice
/// as long together as one after the other: the tests run one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Picks of the random-in-W_I policy on seeds the run never saw: (the frame,
/// action index, whether the pick succeeded).
fn probe_picks(seeds: std::ops::Range<u64>, per_episode: usize) -> Vec<(Vec<u8>, usize, bool)> {
    let mut env = UnloadEnv::new(EnvConfig::default()).unwrap();
    let mut picks = Vec::new();
    for seed in seeds {
        let mut observation = env.reset(seed);
        let mut policy = SafeRandomPolicy::new(seed);
        for _ in 0..per_episode {
            let action = policy.act(&observation);
            let step = env.step(action).unwrap();
            picks.push((
                observation.frame().unwrap().to_vec(),
                action.index(),
                step.info.success,
            ));
            observation = step.observation;
            if step.done {
                break;
            }
        }
    }
    picks
}

/// The probability that the learner's Q (min over critics) of a random successful
/// probe pick exceeds that of a random failed one (ROC AUC; 0.5 = no signal).
fn success_auc(learner: &Learner, probes: &[(Vec<u8>, usize, bool)]) -> f64 {
    let frames: Vec<u8> = probes.iter().flat_map(|(f, _, _)| f.clone()).collect();
    let maps = learner.online_q(&frames, probes.len()).unwrap();
    let q: Vec<f32> = probes
        .iter()
        .enumerate()
        .map(|(i, &(_, a, _))| {
            maps.iter()
                .map(|m| m.double_value(&[i as i64, a as i64]) as f32)
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    let of = |success: bool| -> Vec<f32> {
        probes
            .iter()
            .zip(&q)
            .filter(|(p, _)| p.2 == success)
            .map(|(_, &q)| q)
            .collect()
    };
    let (successes, failures) = (of(true), of(false));
    assert!(
        !successes.is_empty() && !failures.is_empty(),
        "the probe set needs successes and failures"
    );
    let above: f64 = successes
        .iter()
        .flat_map(|s| failures.iter().map(move |f| (s, f)))
        .map(|(s, f)| {
            if s > f {
                1.0
            } else if s == f {
                0.5
            } else {
                0.0
            }
        })
        .sum();
    above / (successes.len() * failures.len()) as f64
}

fn test_config(env_steps: u64) -> TrainConfig {
    let mut config = TrainConfig::preset("quick").unwrap();
    config.learner.network.width_divisor = 8;
    config.learner.batch_size = 8;
    config.replay.rate_limiter.min_size = 40;
    config.replay.rate_limiter.samples_per_insert = 8.0;
    // The least drift the limiter allows (about 17 updates): the updates keep up with the
    // env steps however busy the machine is (at 400, a loaded learner reached env step
    // 100 with 8 updates).
    config.replay.rate_limiter.tolerance = 132.0;
    config.schedule.env_steps = env_steps;
    config.schedule.random_steps = 40;
    config.schedule.eval_every_episodes = 2;
    config.schedule.eval_episodes = 2;
    config.validate().unwrap();
    config
}

/// [`test_config`] with a quarter of an update per env step: for the tests of the run,
/// not of what it learns.
fn plumbing_config(env_steps: u64) -> TrainConfig {
    let mut config = test_config(env_steps);
    common::few_updates(&mut config);
    config.validate().unwrap();
    config
}

/// A test-sized run of `config` from seed 3 into a fresh directory named for `test`.
fn first_run(test: &str, config: TrainConfig) -> (TrainSummary, RunOptions) {
    let out = std::env::temp_dir().join(format!("unload-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let options = RunOptions {
        out,
        resume: None,
        seed: 3,
        shutdown: unload_replay::Shutdown::new(),
    };
    let first = train_single_process(config, options.clone()).expect("training runs");
    assert!(first.env_steps >= 100 && first.updates > 0, "{first:?}");
    (first, options)
}

#[test]
#[ignore = "slow tier (scripts/test.sh --slow): learning- and numeric-quality thresholds"]
fn a_short_run_ranks_successful_picks_above_failed_ones_and_bf16_keeps_its_targets() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (first, options) = first_run("train-learns", test_config(100));
    let out = options.out.clone();
    let mut env = UnloadEnv::new(EnvConfig::default()).unwrap();
    let random = evaluate(
        &mut env,
        &evaluation_seeds(unload_sim::SceneFamily::PAPER, 3, 2),
        &mut RandomPolicy::new(3),
    )
    .unwrap();
    assert!(
        first.final_eval.picks > random.picks,
        "greedy picks {} must beat uniform random over all pixels {}",
        first.final_eval.picks,
        random.picks
    );
    // The masked greedy policy beats uniform random even untrained; a Q map that ranks
    // successful picks above failed ones on unseen walls comes only from updates (an
    // untrained net can rank them either way by its pixel-position bias: compare).
    let mut config = test_config(100).learner;
    config.seed = options.seed; // the run's own initial weights
    let (trained, _) = Learner::resume(&out.join("checkpoint"), config.clone()).unwrap();
    let untrained = Learner::new(config).unwrap();
    let probes = probe_picks(1000..1008, 15);
    let (auc, auc_untrained) = (
        success_auc(&trained, &probes),
        success_auc(&untrained, &probes),
    );
    assert!(
        auc > 0.6 && auc > auc_untrained + 0.15,
        "Q must rank successful picks above failed ones on {} probe picks: AUC {auc:.3} \
         trained, {auc_untrained:.3} untrained",
        probes.len()
    );
    // `unload bench precision` compares bf16 with fp32 on the run's weights and replay
    // (its config only for the replay's capacity and alpha).
    let config_path = out.join("run.toml");
    let resumed_config = test_config(first.env_steps);
    std::fs::write(&config_path, resumed_config.to_toml().unwrap()).unwrap();
    let precision = std::process::Command::new(env!("CARGO_BIN_EXE_unload"))
        .args(["bench", "precision", "--batches", "2", "--json", "--run"])
        .arg(&out)
        .arg("--config")
        .arg(&config_path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&precision.stdout);
    assert!(
        precision.status.success(),
        "{}",
        String::from_utf8_lossy(&precision.stderr)
    );
    let effect: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(effect["transitions"], 2 * resumed_config.learner.batch_size);
    // bf16 keeps 8 mantissa bits: targets within 1 %, most priority pairs in order.
    let relative =
        effect["mean_target_error"].as_f64().unwrap() / effect["mean_abs_target"].as_f64().unwrap();
    assert!(relative > 0.0 && relative < 0.01, "{effect}");
    assert!(
        effect["priority_order_agreement"].as_f64().unwrap() > 0.5,
        "{effect}"
    );

    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn short_run_writes_metrics_and_resumes() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (first, options) = first_run("train-test", plumbing_config(100));
    let out = options.out.clone();
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert!(
        csv.lines().count() >= 2,
        "metrics.csv has a header and rows:\n{csv}"
    );
    assert!(image::open(out.join("curves.png")).is_ok());

    // A fresh run into the same directory is refused; --resume continues the counters.
    assert!(train_single_process(plumbing_config(100), options.clone()).is_err());
    let resumed = train_single_process(
        plumbing_config(first.env_steps + 40),
        RunOptions {
            resume: Some(out.join("checkpoint")),
            ..options
        },
    )
    .expect("resumed training runs");
    assert!(
        resumed.env_steps >= first.env_steps + 40,
        "{resumed:?} after {first:?}"
    );
    assert!(
        resumed.updates > first.updates,
        "the update counter continues: {resumed:?} after {first:?}"
    );

    // `unload eval` plays the checkpoint greedily and saves frames; a missing one is a
    // clear error.
    let frames = out.join("frames");
    let eval = std::process::Command::new(env!("CARGO_BIN_EXE_unload"))
        .args(["eval", "--episodes", "1", "--json", "--checkpoint"])
        .arg(out.join("checkpoint"))
        .arg("--save-frames")
        .arg(&frames)
        .output()
        .unwrap();
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    let stdout = String::from_utf8(eval.stdout).unwrap();
    let mean: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert!(mean["mean"]["picks"].as_f64().unwrap() > 0.0, "{stdout}");
    assert!(
        frames.join("episode000.gif").is_file() && frames.join("episode000_full.png").is_file()
    );
    let missing = std::process::Command::new(env!("CARGO_BIN_EXE_unload"))
        .args(["eval", "--checkpoint"])
        .arg(out.join("no-such-checkpoint"))
        .output()
        .unwrap();
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no checkpoint"));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn ablation_writes_a_row_per_run_and_its_pictures_and_skips_finished_runs() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = std::env::temp_dir().join(format!("unload-ablation-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let config = out.join("config.toml");
    std::fs::write(&config, test_config(60).to_toml().unwrap()).unwrap();
    let ablation = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_unload"))
            .args([
                "ablation",
                "--seeds",
                "1",
                "--eval-episodes",
                "1",
                "--config",
            ])
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap()
    };
    let first = ablation();
    let stderr = String::from_utf8_lossy(&first.stderr);
    assert!(first.status.success(), "{stderr}");
    let csv = std::fs::read_to_string(out.join("ablation.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len(), 4, "{csv}");
    for (row, variant) in rows.iter().zip([
        "false,binary",
        "false,vertical",
        "true,binary",
        "true,vertical",
    ]) {
        assert!(row.starts_with(&format!("{variant},0,")), "{csv}");
    }
    // With the mask off the barely trained greedy policy picks outside W_I; with it on,
    // rarely (seen: 1 of 42 once).
    let outside = |row: &str| row.split(',').nth(5).unwrap().parse::<f64>().unwrap();
    assert!(outside(rows[0]) > 0.2, "{csv}");
    for masked in &rows[2..] {
        assert!(outside(masked) < outside(rows[0]) / 4.0, "{csv}");
    }
    for picture in ["ablation-curves.png", "ablation-box.png"] {
        assert!(image::open(out.join(picture)).is_ok(), "{picture}");
    }

    let again = ablation();
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(again.status.success(), "{stderr}");
    assert_eq!(stderr.matches("done earlier").count(), 4, "{stderr}");
    assert_eq!(
        std::fs::read_to_string(out.join("ablation.csv")).unwrap(),
        csv
    );
    // Finished runs are reused, so other options on the same directory are refused.
    let other = std::process::Command::new(env!("CARGO_BIN_EXE_unload"))
        .args([
            "ablation",
            "--seeds",
            "1",
            "--eval-episodes",
            "2",
            "--config",
        ])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&other.stderr);
    assert!(
        !other.status.success() && stderr.contains("another config"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn a_shutdown_mid_run_stops_cleanly_with_a_checkpoint() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let out = std::env::temp_dir().join(format!("unload-train-stop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let shutdown = unload_replay::Shutdown::new();
    let options = RunOptions {
        out: out.clone(),
        resume: None,
        seed: 5,
        shutdown: shutdown.clone(),
    };
    let run = std::thread::spawn(move || train_single_process(plumbing_config(1_000_000), options));
    // The first evaluation writes the checkpoint; stop the run after it.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    while !unload_networks::checkpoint_exists(&out.join("checkpoint")) {
        assert!(
            std::time::Instant::now() < deadline,
            "no checkpoint within 300 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    shutdown.request();
    let summary = run.join().unwrap().expect("a stopped run is not an error");
    assert!(!summary.complete && summary.env_steps > 0, "{summary:?}");
    let (_, meta) = Learner::resume(&out.join("checkpoint"), test_config(1).learner).unwrap();
    assert_eq!(
        meta.updates, summary.updates,
        "the stop wrote the last updates"
    );
    std::fs::remove_dir_all(&out).unwrap();
}
