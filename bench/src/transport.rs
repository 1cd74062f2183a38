//! `unload bench transport`: what one transition costs on the remote actors' wire,
//! per codec and chunk size, on real simulator transitions (random-safe episodes):
//! bytes, encode and decode time, and the transitions per second a 1 and a 10 Gbit/s
//! link carry (the smaller of what the link and one head core decoding allow). The
//! baseline is the raw `Transition` (33,320 bytes) in the same run. Then the live
//! links ([`crate::links`]): remote senders over Zenoh through a real bridge
//! into a real replay, against iceoryx2 senders, side by side.

use std::time::{Duration, Instant};

use serde::Serialize;
use unload_remote::wire::{ActorMessage, Chunk};
use unload_replay::Transition;

/// Arguments of `unload bench transport`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Random-safe episodes whose transitions are encoded.
    #[arg(long, default_value_t = 3)]
    pub episodes: u64,
    /// Encode + decode passes over them (the fastest pass counts).
    #[arg(long, default_value_t = 5)]
    pub passes: usize,
    /// Seconds each transport's senders send for.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=600))]
    pub seconds: u64,
}

/// One codec at one chunk size.
#[derive(Serialize)]
struct Row {
    codec: &'static str,
    chunk: usize,
    bytes_per_transition: f64,
    ratio_vs_raw: f64,
    encode_us_per_transition: f64,
    decode_us_per_transition: f64,
    transitions_per_s_1gbit: f64,
    transitions_per_s_10gbit: f64,
}

fn measure(ts: &[Transition], chunk: usize, lz4: bool, passes: usize) -> anyhow::Result<Row> {
    let (mut encode, mut decode, mut bytes) = (f64::MAX, f64::MAX, 0usize);
    for _ in 0..passes {
        let start = Instant::now();
        let messages: Vec<Vec<u8>> = ts
            .chunks(chunk)
            .map(|c| ActorMessage::Chunk(Chunk::pack(0, 0, c, lz4)).encode(0))
            .collect();
        encode = encode.min(start.elapsed().as_secs_f64());
        let start = Instant::now();
        for message in &messages {
            let ActorMessage::Chunk(chunk) = ActorMessage::decode(message, 0)? else {
                anyhow::bail!("a chunk decoded as another message");
            };
            std::hint::black_box(chunk.transitions()?);
        }
        decode = decode.min(start.elapsed().as_secs_f64());
        bytes = messages.iter().map(Vec::len).sum();
    }
    let n = ts.len() as f64;
    let per = bytes as f64 / n;
    let decode_rate = n / decode;
    let link = |gbit: f64| (gbit * 1e9 / 8.0 / per).min(decode_rate);
    Ok(Row {
        codec: if lz4 { "lz4" } else { "none" },
        chunk,
        bytes_per_transition: per,
        ratio_vs_raw: size_of::<Transition>() as f64 / per,
        encode_us_per_transition: encode / n * 1e6,
        decode_us_per_transition: decode / n * 1e6,
        transitions_per_s_1gbit: link(1.0),
        transitions_per_s_10gbit: link(10.0),
    })
}

/// Runs the benchmark and prints its result.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ts = unload_actors::sample_transitions::random_safe(args.episodes)?;
    let mut rows = Vec::new();
    for chunk in [1, 4, 16] {
        for lz4 in [false, true] {
            rows.push(measure(&ts, chunk, lz4, args.passes.max(1))?);
        }
    }
    let raw = size_of::<Transition>();
    let links = crate::links::measure(ts.clone(), Duration::from_secs(args.seconds))?;
    if args.json {
        let mut report = serde_json::json!({
            "transitions": ts.len(),
            "raw_transition_bytes": raw,
            "rows": rows,
        });
        if let (Some(report), Some(links)) = (report.as_object_mut(), links.as_object()) {
            report.extend(links.clone());
        }
        println!("{report}");
    } else {
        println!("{} transitions; raw Transition {raw} bytes", ts.len());
        for r in &rows {
            println!(
                "{:>4} chunk {:>2}: {:>8.0} B/transition ({:.2}x smaller), encode {:.1} us, decode {:.1} us; {:.0}/s at 1 Gbit/s, {:.0}/s at 10 Gbit/s",
                r.codec,
                r.chunk,
                r.bytes_per_transition,
                r.ratio_vs_raw,
                r.encode_us_per_transition,
                r.decode_us_per_transition,
                r.transitions_per_s_1gbit,
                r.transitions_per_s_10gbit
            );
        }
        println!("{}", serde_json::to_string_pretty(&links)?);
    }
    Ok(())
}
