//! `unload bench python`: decisions per second of the simulator driven from Python (the
//! `unload_gym` package, `scripts/setup_python.sh`), against the Rust-only figures of
//! `unload bench sim` for the same policies and episodes in the same run; the vector env
//! of N = 1, 2 and the core count against N separate Python-driven envs; and, as the
//! machine's own ceiling for N = 2, the scripted episodes on two Rust threads at once.

use crate::system::barred;
use anyhow::{Context, Result, ensure};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::process::Command;
use unload_sim::EnvConfig;
use unload_sim::bench::{bench_random_safe, bench_scripted};

/// Arguments of `unload bench python`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Episodes per policy (the medians are over these).
    #[arg(long, default_value_t = 5)]
    pub episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Steps of each vector env and of each set of separate envs.
    #[arg(long, default_value_t = 150)]
    pub steps: usize,
    /// Runs of each vector figure (the median is reported; runs are interleaved).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// The Python interpreter that has `unload_gym` installed.
    #[arg(long, default_value = ".venv/bin/python")]
    pub python: PathBuf,
}

/// Decisions/s of two threads each playing `unload bench sim`'s scripted episodes at once
/// (the sum of their medians).
fn two_threads_scripted(config: &EnvConfig, episodes: usize, seed: u64) -> Result<f64> {
    let runs = std::thread::scope(|scope| {
        let threads: Vec<_> = (0..2)
            .map(|_| scope.spawn(|| bench_scripted(config.clone(), episodes, seed)))
            .collect();
        threads
            .into_iter()
            .map(|t| {
                t.join()
                    .map_err(|_| anyhow::anyhow!("a benchmark thread panicked"))?
            })
            .collect::<Result<Vec<_>>>()
    })?;
    Ok(runs.iter().map(|r| r.decisions_per_s).sum())
}

/// Runs the benchmark and prints one JSON object.
pub fn run(args: Args) -> Result<()> {
    ensure!(args.episodes >= 1, "--episodes must be at least 1");
    ensure!(args.steps >= 1, "--steps must be at least 1");
    ensure!(args.repeats >= 1, "--repeats must be at least 1");
    let config = EnvConfig::default();
    eprintln!("bench python: Rust-only episodes (unload bench sim)");
    let rust_random = bench_random_safe(config.clone(), args.episodes, args.seed)?;
    let rust_scripted = bench_scripted(config.clone(), args.episodes, args.seed)?;
    eprintln!("bench python: the same scripted episodes on two Rust threads at once");
    let rust_two = two_threads_scripted(&config, args.episodes, args.seed)?;
    eprintln!("bench python: the same episodes and the vector envs from Python");
    let output = Command::new(&args.python)
        .args(["-m", "unload_gym.bench", "--json"])
        .args(["--episodes", &args.episodes.to_string()])
        .args(["--seed", &args.seed.to_string()])
        .args(["--steps", &args.steps.to_string()])
        .args(["--repeats", &args.repeats.to_string()])
        .env("OMP_NUM_THREADS", "1")
        .output()
        .with_context(|| format!("cannot run {}", args.python.display()))?;
    ensure!(
        output.status.success(),
        "{} -m unload_gym.bench failed ({}): {}\nbuild and install the package with \
         ./scripts/setup_python.sh",
        args.python.display(),
        output.status,
        String::from_utf8_lossy(&output.stderr).trim()
    );
    let python: Value = serde_json::from_slice(&output.stdout)
        .context("unload_gym.bench printed no JSON object")?;
    let single = |kind: &str, rust: f64| {
        let from_python = python["single"][kind]["decisions_per_s"].as_f64();
        json!({
            "rust_decisions_per_s": rust,
            "python_decisions_per_s": from_python,
            "python_vs_rust": barred(from_python.map(|p| p / rust), ">= 0.8", |r| r >= 0.8),
            "python_picks": python["single"][kind]["picks"],
            "sync_ceiling_2_vs_1": python["single"][kind]["sync_ceiling_2_vs_1"],
        })
    };
    let vectors = python["vector"].as_array().cloned().unwrap_or_default();
    // N = 2 against N = 1, stepping the same way.
    let scaling = |key: &str| {
        let rate = |n: u64| {
            vectors
                .iter()
                .find(|v| v["num_envs"].as_u64() == Some(n))
                .and_then(|v| v[key].as_f64())
        };
        let ratio = rate(2).zip(rate(1)).map(|(two, one)| two / one);
        barred(ratio, ">= 1.7", |s| s >= 1.7)
    };
    let report = json!({
        "single": {
            "random-safe": single("random-safe", rust_random.decisions_per_s),
            "scripted": single("scripted", rust_scripted.decisions_per_s),
        },
        "rust_picks_per_episode": {
            "random-safe": rust_random.picks_per_episode,
            "scripted": rust_scripted.picks_per_episode,
        },
        "vector": vectors,
        "vector_steps": python["steps"],
        "vector_repeats": python["repeats"],
        "vector_2_vs_1": {
            "random-safe": scaling("vector_decisions_per_s"),
            "random-safe_async": scaling("async_decisions_per_s"),
            "scripted": scaling("scripted_vector_decisions_per_s"),
            // The machine's own ceiling: two Rust threads of scripted episodes, no Python.
            "rust_scripted_two_threads": rust_two / rust_scripted.decisions_per_s,
        },
        "cores": std::thread::available_parallelism().map_or(1, |n| n.get()),
    });
    println!("{report}");
    Ok(())
}
