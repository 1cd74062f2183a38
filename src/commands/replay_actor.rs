//! `unload replay-actor` (hidden): a synthetic actor process that publishes
//! transitions to a replay service, for tests and `unload bench replay`.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use unload_actors::sample_transitions::synthetic_transition;
use unload_replay::transport::ipc::IpcSink;
use unload_replay::{Shutdown, TransitionSink};

/// Arguments of `unload replay-actor`.
#[derive(clap::Args)]
pub struct Args {
    /// The service's config and name.
    #[command(flatten)]
    pub service: super::replay::ServiceArgs,
    /// This actor's id.
    #[arg(long)]
    pub actor_id: u32,
    /// Episodes to send.
    #[arg(long, default_value_t = 10)]
    pub episodes: u64,
    /// Decisions per episode.
    #[arg(long, default_value_t = 42)]
    pub steps: u16,
    /// Transitions per send.
    #[arg(long, default_value_t = 16)]
    pub chunk: usize,
    /// Pause after each send, microseconds.
    #[arg(long, default_value_t = 0)]
    pub pause_us: u64,
    /// After each send, wait until the service confirms it has the chunk, and print
    /// each send's milliseconds from send to confirmation (`send_to_insert_ms`).
    #[arg(long)]
    pub flush_each: bool,
}

fn unix_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Sends `episodes * steps` transitions, waits until the service confirmed them all,
/// and prints `{"actor_id", "sent", "start_unix_s", "end_unix_s", "send_to_insert_ms"}`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.service.load()?;
    let mut sink = IpcSink::connect(&config, Shutdown::on_signals()?, Duration::from_secs(30))?;
    let start = unix_s();
    let started = Instant::now();
    let mut chunk = Vec::with_capacity(args.chunk);
    let mut latencies = Vec::new();
    for episode in 0..args.episodes {
        for step in 0..args.steps {
            chunk.push(synthetic_transition(
                args.actor_id,
                episode,
                step,
                args.steps,
            ));
            if chunk.len() == args.chunk {
                let sent = Instant::now();
                sink.send(&chunk)?;
                chunk.clear();
                if args.flush_each {
                    sink.flush(Duration::from_secs(10))?;
                    latencies.push(sent.elapsed().as_secs_f64() * 1e3);
                }
                if args.pause_us > 0 {
                    std::thread::sleep(Duration::from_micros(args.pause_us));
                }
            }
        }
    }
    sink.send(&chunk)?;
    sink.flush(Duration::from_secs(60))?;
    println!(
        "{}",
        serde_json::json!({
            "actor_id": args.actor_id,
            "sent": sink.sent(),
            "start_unix_s": start,
            "end_unix_s": start + started.elapsed().as_secs_f64(),
            "send_to_insert_ms": latencies,
        })
    );
    Ok(())
}
