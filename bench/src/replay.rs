//! `unload bench replay`: in-process insert/sample/update speed of the prioritized
//! replay, and iceoryx2 throughput between real processes (4 actors -> service ->
//! learner). Prints one JSON object with the bars next to the measurements.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::Context;
use unload_launcher::supervisor::ChildGuard;
use unload_replay::{
    Batch, BatchWriter, OBS_BYTES, PrioritizedReplay, ReplayConfig, SampleKey, SampledTransition,
};

use unload_actors::sample_transitions::synthetic_transition;

/// Arguments of `unload bench replay`.
#[derive(clap::Args)]
pub struct Args {
    /// Print the JSON object (the only output format).
    #[arg(long)]
    pub json: bool,
    /// Transitions per actor process in the iceoryx2 phase.
    #[arg(long, default_value_t = 10_000)]
    pub ipc_transitions_per_actor: u64,
    /// Batches of 64 the learner process asks for.
    #[arg(long, default_value_t = 3_000)]
    pub ipc_batches: u64,
}

/// Runs both phases and prints the JSON object.
pub fn run(args: Args) -> anyhow::Result<()> {
    let local = in_process()?;
    let ipc = between_processes(&args)?;
    let bars = serde_json::json!({
        "insert_per_s": ">= 100000",
        "sample64_us": "<= 100",
        "update64_us": "<= 20",
        "ipc_transitions_per_s": ">= 20000",
        "ipc_lost": "== 0",
        "ipc_batches_per_s": ">= 1000",
    });
    let pass = serde_json::json!({
        "insert_per_s": local.insert_per_s >= 100_000.0,
        "sample64_us": local.sample64_us <= 100.0,
        "update64_us": local.update64_us <= 20.0,
        "ipc_transitions_per_s": ipc.transitions_per_s >= 20_000.0,
        "ipc_lost": ipc.lost == 0,
        "ipc_batches_per_s": ipc.batches_per_s >= 1_000.0,
    });
    println!(
        "{}",
        serde_json::json!({
            "insert_per_s": local.insert_per_s,
            "sample64_us": local.sample64_us,
            "sample64_keys_only_us": local.sample64_keys_only_us,
            "memcpy64_floor_us": local.memcpy64_floor_us,
            "update64_us": local.update64_us,
            "ipc_transitions_per_s": ipc.transitions_per_s,
            "ipc_lost": ipc.lost,
            "ipc_batches_per_s": ipc.batches_per_s,
            "ipc_actors": 4,
            "ipc_transitions": ipc.transitions,
            "capacity": local.capacity,
            "bytes_per_transition": local.bytes_per_transition,
            "bars": bars,
            "pass": pass,
        })
    );
    Ok(())
}

struct Local {
    insert_per_s: f64,
    sample64_us: f64,
    sample64_keys_only_us: f64,
    memcpy64_floor_us: f64,
    update64_us: f64,
    capacity: usize,
    bytes_per_transition: f64,
}

fn in_process() -> anyhow::Result<Local> {
    let params = ReplayConfig::default().replay;
    let capacity = params.capacity;
    let mut replay = PrioritizedReplay::new(params);
    // One actor's consecutive decisions (s' = next s), as actors send them.
    let steps = 1024u16;
    let pool: Vec<_> = (0..steps)
        .map(|s| synthetic_transition(0, 0, s, steps))
        .collect();
    for i in 0..capacity {
        replay.insert(&pool[i % pool.len()]);
    }
    let bytes_per_transition = replay.bytes_in_memory() as f64 / replay.len() as f64;
    // Timed inserts into the full replay (each evicts the oldest).
    let n = 200_000;
    let start = Instant::now();
    for i in 0..n {
        replay.insert(&pool[i % pool.len()]);
    }
    let insert_per_s = n as f64 / start.elapsed().as_secs_f64();

    let mut batch = Batch::default();
    replay.sample_into(64, &mut batch);
    let rounds = 2_000;
    let start = Instant::now();
    for _ in 0..rounds {
        replay.sample_into(64, &mut batch);
    }
    let sample64_us = start.elapsed().as_secs_f64() * 1e6 / rounds as f64;

    // The same draws without copying frames: what the tree and the weights cost.
    let mut keys_only = KeysOnly::default();
    let start = Instant::now();
    for _ in 0..rounds {
        replay.sample_into(64, &mut keys_only);
    }
    let sample64_keys_only_us = start.elapsed().as_secs_f64() * 1e6 / rounds as f64;
    let memcpy64_floor_us = memcpy_floor(replay.frames_live());

    let keys: Vec<Vec<SampleKey>> = (0..64)
        .map(|_| replay.sample(64).expect("full").keys)
        .collect();
    let priorities: Vec<f32> = (0..64).map(|i| 0.01 + i as f32 * 0.1).collect();
    let rounds = 20_000;
    let start = Instant::now();
    for r in 0..rounds {
        replay.update_priorities(&keys[r % keys.len()], &priorities);
    }
    let update64_us = start.elapsed().as_secs_f64() * 1e6 / rounds as f64;
    Ok(Local {
        insert_per_s,
        sample64_us,
        sample64_keys_only_us,
        memcpy64_floor_us,
        update64_us,
        capacity,
        bytes_per_transition,
    })
}

/// Records keys and weights only.
#[derive(Default)]
struct KeysOnly(Vec<(SampleKey, f32)>);

impl BatchWriter for KeysOnly {
    fn reserve(&mut self, len: usize) {
        self.0.resize(
            len,
            (
                SampleKey {
                    slot: 0,
                    generation: 0,
                },
                0.0,
            ),
        );
    }
    fn write(&mut self, index: usize, item: &SampledTransition<'_>) {
        self.0[index] = (item.key, item.weight);
    }
}

/// Microseconds to copy 128 frames (a batch's s and s') from random places of a
/// buffer as large as the replay's frames: the memory-bandwidth floor of a gather.
fn memcpy_floor(frames: usize) -> f64 {
    let source = vec![1u8; frames * OBS_BYTES];
    let mut target = vec![0u8; 128 * OBS_BYTES];
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let rounds = 1_000;
    let start = Instant::now();
    for _ in 0..rounds {
        for i in 0..128 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let f = (x % frames as u64) as usize;
            target[i * OBS_BYTES..(i + 1) * OBS_BYTES]
                .copy_from_slice(&source[f * OBS_BYTES..(f + 1) * OBS_BYTES]);
        }
        std::hint::black_box(&target);
    }
    start.elapsed().as_secs_f64() * 1e6 / rounds as f64
}

struct Ipc {
    transitions: u64,
    transitions_per_s: f64,
    lost: u64,
    batches_per_s: f64,
}

fn spawn(exe: &PathBuf, args: &[&str]) -> anyhow::Result<ChildGuard> {
    let child = Command::new(exe)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("cannot start {} {}", exe.display(), args.join(" ")))?;
    Ok(ChildGuard(child))
}

/// Waits for the child and parses the last stdout line as JSON.
fn finish(mut guard: ChildGuard, what: &str) -> anyhow::Result<serde_json::Value> {
    let mut out = String::new();
    guard
        .stdout
        .take()
        .context("stdout")?
        .read_to_string(&mut out)?;
    let status = guard.wait()?;
    anyhow::ensure!(status.success(), "{what} failed ({status})");
    let line = out
        .lines()
        .last()
        .with_context(|| format!("{what} printed nothing"))?;
    serde_json::from_str(line).with_context(|| format!("{what} printed {line:?}"))
}

fn between_processes(args: &Args) -> anyhow::Result<Ipc> {
    let exe = std::env::current_exe()?;
    let dir = std::env::temp_dir().join(format!("unload-bench-replay-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let config = dir.join("replay.toml");
    std::fs::write(
        &config,
        format!(
            "[rate_limiter]\nmin_size = 64\ntolerance = inf\n\
             [service]\nname = \"unload-bench/replay-{}\"\nsnapshot_path = \"\"\nmax_actors = 8\n",
            std::process::id()
        ),
    )?;
    let config = config
        .to_str()
        .context("temp path is not UTF-8")?
        .to_string();
    let result = (|| {
        let service = spawn(&exe, &["replay", "--config", &config])?;
        let steps = 42u64;
        let episodes = args.ipc_transitions_per_actor.div_ceil(steps).to_string();
        let actors = (0..4)
            .map(|id| {
                spawn(
                    &exe,
                    &[
                        "replay-actor",
                        "--config",
                        &config,
                        "--actor-id",
                        &id.to_string(),
                        "--episodes",
                        &episodes,
                    ],
                )
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let (mut sent, mut first, mut last) = (0u64, f64::INFINITY, 0f64);
        for actor in actors {
            let r = finish(actor, "actor")?;
            sent += r["sent"].as_u64().context("sent")?;
            first = first.min(r["start_unix_s"].as_f64().context("start")?);
            last = last.max(r["end_unix_s"].as_f64().context("end")?);
        }
        let batches = args.ipc_batches.to_string();
        let learner = finish(
            spawn(
                &exe,
                &["replay-learner", "--config", &config, "--batches", &batches],
            )?,
            "learner",
        )?;
        let status = Command::new("kill")
            .args(["-TERM", &service.0.id().to_string()])
            .status()?;
        anyhow::ensure!(status.success(), "cannot signal the replay service");
        let summary = finish(service, "replay service")?;
        let inserts = summary["inserts"].as_u64().context("inserts")?;
        let gaps = summary["lost"].as_u64().context("lost")?;
        Ok(Ipc {
            transitions: sent,
            transitions_per_s: sent as f64 / (last - first),
            lost: sent.saturating_sub(inserts) + gaps,
            batches_per_s: learner["batches_per_s"].as_f64().context("batches_per_s")?,
        })
    })();
    let _ = std::fs::remove_dir_all(&dir);
    result
}
