//! `unload bench learner`: milliseconds per learner update (batch 64 by default) and
//! per batch-1 action (fastest of the timed runs, and their mean), in Rust (tch) and, in the same invocation, in the PyTorch
//! reference `scripts/bench_learner_torch.py` (its fastest mode, same thread count),
//! printed as one JSON object.

use std::path::PathBuf;
use std::process::Command;

use anyhow::Context;
use serde_json::{Value, json};
use unload_launcher::training_config::TrainConfig;
use unload_learner::bench::{BenchSpec, measure};
use unload_networks::{DeviceChoice, Precision};

/// Arguments.
#[derive(clap::Args)]
pub struct Args {
    /// Print only the JSON object (otherwise also a short summary on stderr).
    #[arg(long)]
    json: bool,
    /// Channel width divisor of the network (1 = the paper's).
    #[arg(long, default_value_t = 1)]
    width_divisor: usize,
    /// Intra-op threads for both libtorch and PyTorch (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Transitions per update.
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Timed updates (after one warm-up update); the fastest is reported.
    #[arg(long, default_value_t = 3)]
    updates: usize,
    /// Timed batch-1 actions (after three warm-up actions).
    #[arg(long, default_value_t = 20)]
    acts: usize,
    /// Rust precision: auto (bf16 where fast), fp32 or bf16.
    #[arg(long, default_value = "auto")]
    precision: String,
    /// Device of both: cpu, or cuda (needs a build with `--features cuda` and a GPU).
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Python with torch 2.11.0 [default: the repo's .venv-bench, made by
    /// scripts/setup_bench.sh].
    #[arg(long)]
    python: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let mut config = TrainConfig::preset("paper")?.learner;
    config.network.width_divisor = args.width_divisor;
    config.batch_size = args.batch;
    config.precision = match args.precision.as_str() {
        "auto" => Precision::Auto,
        "fp32" => Precision::Fp32,
        "bf16" => Precision::Bf16,
        other => anyhow::bail!("--precision {other:?}: use auto, fp32 or bf16"),
    };
    config.device = match args.device.as_str() {
        "cpu" => DeviceChoice::Cpu,
        "cuda" => DeviceChoice::Cuda,
        other => anyhow::bail!("--device {other:?}: use cpu or cuda"),
    };
    config.validate()?;

    let rust = measure(&BenchSpec {
        config,
        threads,
        updates: args.updates,
        acts: args.acts,
    })?;
    let (rust_update_ms, rust_act_ms) = (rust.update_ms, rust.act_ms);

    let torch = torch_reference(&args, threads);
    let field = |key: &str| {
        torch
            .as_ref()
            .ok()
            .and_then(|t| t.get(key).cloned())
            .unwrap_or(Value::Null)
    };
    let torch_update_ms = field("update_ms").as_f64();
    let torch_act_ms = field("act_ms").as_f64();
    let report = json!({
        "params": rust.params,
        "torch_params": field("params"),
        "width_divisor": args.width_divisor,
        "batch": args.batch,
        "threads": threads,
        "timed_updates": args.updates,
        "timed_acts": args.acts,
        "mode": rust.mode,
        "torch_mode": field("mode"),
        "device": args.device,
        "torch_version": field("torch_version"),
        "rust_update_ms": rust_update_ms,
        "torch_update_ms": torch_update_ms,
        "rust_update_mean_ms": rust.update_mean_ms,
        "torch_update_mean_ms": field("update_mean_ms"),
        "update_ratio": torch_update_ms.map(|t| rust_update_ms / t),
        "rust_act_ms": rust_act_ms,
        "torch_act_ms": torch_act_ms,
        "rust_act_mean_ms": rust.act_mean_ms,
        "torch_act_mean_ms": field("act_mean_ms"),
        "act_ratio": torch_act_ms.map(|t| rust_act_ms / t),
        "torch_error": torch.as_ref().err().map(|e| format!("{e:#}")),
    });
    if !args.json {
        eprintln!(
            "learner update: rust {rust_update_ms:.0} ms, torch {} ms; batch-1 action: rust {rust_act_ms:.1} ms, torch {} ms",
            torch_update_ms.map_or("-".into(), |t| format!("{t:.0}")),
            torch_act_ms.map_or("-".into(), |t| format!("{t:.1}")),
        );
    }
    println!("{report}");
    Ok(())
}

/// Runs the PyTorch reference and parses its JSON line; an error says how to set it up.
fn torch_reference(args: &Args, threads: usize) -> anyhow::Result<Value> {
    // The workspace root, above this crate.
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let script = root.join("scripts/bench_learner_torch.py");
    let python = args
        .python
        .clone()
        .unwrap_or_else(|| root.join(".venv-bench/bin/python"));
    if !python.exists() {
        anyhow::bail!(
            "{} not found: run ./scripts/setup_bench.sh to make the bench venv (torch 2.11.0), then rerun",
            python.display()
        );
    }
    let output = Command::new(&python)
        .arg(&script)
        .args(["--width-divisor", &args.width_divisor.to_string()])
        .args(["--threads", &threads.to_string()])
        .args(["--batch", &args.batch.to_string()])
        .args(["--updates", &args.updates.to_string()])
        .args(["--acts", &args.acts.to_string()])
        .args(["--mode", "fastest"])
        .args(["--device", &args.device])
        .output()
        .with_context(|| format!("cannot run {}", python.display()))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        anyhow::bail!(
            "{} failed ({}): {}",
            script.display(),
            output.status,
            stderr.trim()
        );
    }
    let line = stdout.lines().last().unwrap_or_default();
    serde_json::from_str(line)
        .with_context(|| format!("unreadable output of {}: {line:?}", script.display()))
}
