//! `unload soak`: `train --actors 2` (with a Zenoh bridge) under kill -9 of a random role
//! (rounds of the five roles in random order) every 2 to 5 minutes, for an hour by
//! default, sampling every role's memory, descriptors and threads and the IPC files
//! every 10 s. At the end it writes
//! `soak.csv`, `soak.png` and `soak.json` and checks:
//! - memory and descriptors flat after the warm-up (at most 10 % growth);
//! - no file left in /dev/shm or /tmp/iceoryx2 after the final SIGTERM;
//! - the replay's inserts equal the actors' transitions, less what the kills may lose
//!   (the README's crash table);
//! - with `--baseline`, the final checkpoint not worse than that of the same run without
//!   faults, run alongside, on the same held-out seeds.
//!
//! It exits non-zero when a check fails.

mod launch;
mod processes;
mod record;

use anyhow::{Context, ensure};
use launch::Launch;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use record::Sample;
use serde_json::json;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use unload_actors::evaluation::CheckpointPlayer;
use unload_launcher::supervisor::RoleKind;
use unload_launcher::supervisor::inspect::{ipc_files, run_processes};
use unload_launcher::training_config::TrainConfig;
use unload_sim::SceneFamily;
use unload_sim::seeds::held_out;

/// Most growth of a role's memory or descriptors after the warm-up.
const MAX_GROWTH: f64 = 0.10;
/// How far below the fault-free run's picks the faulted run's may land: about twice the
/// spread of the quick preset's final evaluations between seeds.
const EVAL_TOLERANCE: f32 = 0.05;
/// Transitions an actor kill may lose: the rest of an episode (the README's table).
const LOST_PER_ACTOR_KILL: u64 = 200;
/// The roles the soak kills.
const TARGETS: [RoleKind; 5] = [
    RoleKind::Replay,
    RoleKind::Learner,
    RoleKind::Actor(0),
    RoleKind::Actor(1),
    RoleKind::Bridge,
];

/// Arguments of `unload soak`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory of the soak: the run (faulted/), the fault-free run (baseline/), the
    /// config, soak.csv, soak.png and soak.json.
    #[arg(long)]
    pub out: PathBuf,
    /// How long to soak.
    #[arg(long, default_value_t = 60, value_parser = clap::value_parser!(u64).range(1..=1440))]
    pub minutes: u64,
    /// Env steps of the run (more than the quick preset's, so that the time ends it).
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    /// Shortest time between two kills, seconds.
    #[arg(long, default_value_t = 120)]
    pub kill_min_s: u64,
    /// Longest time between two kills, seconds.
    #[arg(long, default_value_t = 300)]
    pub kill_max_s: u64,
    /// Seconds after which memory and descriptors must stay flat.
    #[arg(long, default_value_t = 600)]
    pub warmup_s: u64,
    /// Seconds between two samples.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=600))]
    pub sample_s: u64,
    /// Replay capacity of the run: small enough that the replay is full before the
    /// warm-up ends, so that its memory can be flat.
    #[arg(long, default_value_t = 1500)]
    pub replay_capacity: usize,
    /// Seed of the runs and of the kill schedule.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also run the same training without faults alongside, and compare the final
    /// checkpoints on the same held-out seeds.
    #[arg(long)]
    pub baseline: bool,
    /// Held-out episodes each final checkpoint plays.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: u64,
}

/// Runs the soak, prints its report (JSON) and fails if a check fails.
pub fn run(args: Args) -> anyhow::Result<()> {
    ensure!(
        0 < args.kill_min_s && args.kill_min_s <= args.kill_max_s,
        "--kill-min-s must be at least 1 and at most --kill-max-s"
    );
    let duration = Duration::from_secs(args.minutes * 60);
    ensure!(
        args.warmup_s + 2 * args.sample_s < duration.as_secs(),
        "--warmup-s must leave at least two samples before the end of --minutes"
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let out = std::fs::canonicalize(&args.out)?;
    let config_path = out.join("soak-config.toml");
    let config_text = format!(
        "# The soak's training config: the quick preset with a replay that fills during the\n\
         # warm-up.\nextends = \"quick\"\n\n[replay.replay]\ncapacity = {}\n",
        args.replay_capacity
    );
    std::fs::write(&config_path, &config_text)?;
    let config = TrainConfig::from_toml(&config_text)?;
    let ipc_before: BTreeSet<String> = ipc_files();

    let mut faulted = Launch::start(&out.join("faulted"), &config_path, &args)?;
    let mut baseline = match args.baseline {
        true => Some(Launch::start(&out.join("baseline"), &config_path, &args)?),
        false => None,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut next_kill = kill_delay(&mut rng, &args);
    let mut round: Vec<RoleKind> = Vec::new();
    let (mut samples, mut kills) = (Vec::new(), Vec::new());
    let start = Instant::now();
    let mut next_sample = Duration::ZERO;
    let mut next_report = Duration::from_secs(60);
    while start.elapsed() < duration && faulted.running() {
        let now = start.elapsed();
        if now >= next_sample {
            samples.push(sample(&faulted, now));
            next_sample += Duration::from_secs(args.sample_s);
        }
        if now >= next_kill {
            // Rounds of the roles in random order: every role is killed once in each
            // five kills. A role that is restarting is tried again at the next kill.
            if round.is_empty() {
                round = TARGETS.to_vec();
                round.shuffle(&mut rng);
            }
            let role = round[round.len() - 1];
            let pid = run_processes(&faulted.dir)
                .into_iter()
                .find_map(|(r, pid)| (r == role).then_some(pid));
            if let Some(pid) = pid {
                processes::signal(pid, "KILL")?;
                round.pop();
                kills.push(json!({"t_s": now.as_secs_f64(), "role": role.name(), "pid": pid}));
                eprintln!(
                    "soak: {:.1} min: kill -9 {} (pid {pid})",
                    minutes(now),
                    role.name()
                );
            }
            next_kill = now + kill_delay(&mut rng, &args);
        }
        if now >= next_report {
            eprintln!(
                "soak: {:.0} of {} min, {} kills, {} samples",
                minutes(now),
                args.minutes,
                kills.len(),
                samples.len()
            );
            next_report += Duration::from_secs(60);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    let soaked = start.elapsed();
    eprintln!("soak: stopping the runs after {:.1} min", minutes(soaked));
    let faulted_summary = faulted.stop()?;
    let baseline_summary = baseline.as_mut().map(Launch::stop).transpose()?;
    let leftovers: Vec<String> = ipc_files().difference(&ipc_before).cloned().collect();

    record::write_csv(&out.join("soak.csv"), &samples)?;
    record::write_png(&out.join("soak.png"), &samples)?;
    let window = (300.0_f64).min((soaked.as_secs_f64() - args.warmup_s as f64) / 2.0);
    let growth = record::growth(&samples, args.warmup_s as f64, window);
    let flat = !growth.is_empty() && growth.iter().all(|g| g.growth <= MAX_GROWTH);
    let counters = counters(&faulted_summary, &config, &kills);
    let eval = match &baseline_summary {
        Some(_) => Some(compare_evaluations(&out, args.eval_episodes)?),
        None => None,
    };
    let stopped_cleanly = faulted_summary["failed_stops"]
        .as_array()
        .is_some_and(|f| f.is_empty());
    let checks = json!({
        "memory_and_descriptors_flat": {"met": flat, "bar": format!("<= {MAX_GROWTH} growth after {} s", args.warmup_s), "roles": growth},
        "no_ipc_files_left": {"met": leftovers.is_empty(), "left": leftovers},
        "counters_agree": counters,
        "stopped_cleanly": {"met": stopped_cleanly, "failed_stops": faulted_summary["failed_stops"]},
        "evaluation_not_worse": eval,
    });
    let met = [
        "memory_and_descriptors_flat",
        "no_ipc_files_left",
        "counters_agree",
        "stopped_cleanly",
        "evaluation_not_worse",
    ]
    .iter()
    .all(|k| checks[k].is_null() || checks[k]["met"] == true);
    let report = json!({
        "met": met,
        "minutes": minutes(soaked),
        "kills": kills,
        "checks": checks,
        "faulted": faulted_summary,
        "baseline": baseline_summary,
    });
    std::fs::write(out.join("soak.json"), serde_json::to_vec_pretty(&report)?)?;
    println!("{report}");
    ensure!(
        met,
        "the soak failed a check: see {}",
        out.join("soak.json").display()
    );
    Ok(())
}

fn minutes(d: Duration) -> f64 {
    d.as_secs_f64() / 60.0
}

fn kill_delay(rng: &mut ChaCha8Rng, args: &Args) -> Duration {
    Duration::from_secs(rng.random_range(args.kill_min_s..=args.kill_max_s))
}

fn sample(run: &Launch, now: Duration) -> Sample {
    let processes = run_processes(&run.dir)
        .into_iter()
        .filter_map(|(role, pid)| processes::sample(role, pid))
        .collect();
    let files = ipc_files();
    let shm_files = files.iter().filter(|f| f.starts_with("/dev/shm/")).count();
    Sample {
        t_s: now.as_secs_f64(),
        processes,
        shm_files,
        iceoryx2_files: files.len() - shm_files,
    }
}

/// The replay's inserts against the actors' transitions, with what the kills may lose:
/// per replay kill, a snapshot period of inserts (at twice the run's mean rate) and the
/// actors' shared-memory queues; per actor kill, the rest of an episode.
fn counters(
    summary: &serde_json::Value,
    config: &TrainConfig,
    kills: &[serde_json::Value],
) -> serde_json::Value {
    let sent: u64 = summary["actors"]
        .as_array()
        .map(|a| a.iter().filter_map(|x| x["env_steps"].as_u64()).sum())
        .unwrap_or(0);
    let inserted = summary["env_steps"].as_u64().unwrap_or(0);
    let killed = |role: &str| {
        kills
            .iter()
            .filter(|k| k["role"].as_str().is_some_and(|r| r.starts_with(role)))
            .count() as u64
    };
    let service = &config.replay.service;
    let rate = inserted as f64 / summary["wall_s"].as_f64().unwrap_or(1.0).max(1.0);
    let per_replay_kill = (2.0 * rate * service.snapshot_period_s as f64) as u64
        + 2 * ((service.actor_queue + 1) * service.actor_chunk) as u64;
    let allowed = killed("replay") * per_replay_kill + killed("actor") * LOST_PER_ACTOR_KILL;
    let lost = sent.saturating_sub(inserted);
    json!({
        "met": inserted <= sent && lost <= allowed && sent > 0,
        "actors_sent": sent,
        "replay_inserted": inserted,
        "lost": lost,
        "allowed": allowed,
    })
}

/// Both final checkpoints on the same held-out paper seeds.
fn compare_evaluations(out: &std::path::Path, episodes: u64) -> anyhow::Result<serde_json::Value> {
    let seeds: Vec<u64> = (0..episodes)
        .map(|i| held_out(SceneFamily::PAPER, i))
        .collect();
    let picks = |run: &str| -> anyhow::Result<f32> {
        let dir = out.join(run).join("checkpoint");
        let mut player = CheckpointPlayer::open(&dir, Some(SceneFamily::PAPER))
            .with_context(|| format!("the {run} run's final checkpoint"))?;
        Ok(player.evaluate(&seeds)?.picks)
    };
    let (faulted, baseline) = (picks("faulted")?, picks("baseline")?);
    Ok(json!({
        "met": faulted >= baseline - EVAL_TOLERANCE,
        "bar": format!(">= baseline - {EVAL_TOLERANCE}"),
        "faulted_picks": faulted,
        "baseline_picks": baseline,
        "episodes": episodes,
    }))
}
