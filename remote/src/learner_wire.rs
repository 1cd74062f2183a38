//! What travels between a remote learner and the head's bridge: every request starts
//! with a [`wire::Header`](super::wire::Header) and the learner's process token
//! (one learner at a time: the bridge tells them apart by it). Requests:
//! [`Kind::Sample`] (a batch size and how long the bridge may wait for it),
//! [`Kind::Priorities`] (keys and new priorities) and [`Kind::Publish`] (a
//! [`PolicyWeights`](unload_learner::PolicyWeights) blob). A sample's answer is
//! empty (no batch yet) or a [`Batch`], its arrays packed one after the other and
//! optionally lz4-compressed. Each receiver checks every length and value.

use anyhow::{bail, ensure};
use unload_replay::LeReader;
use unload_replay::{Batch, MASK_WORDS, NUM_ACTIONS, OBS_BYTES, ReplayProgress, SampleKey};

use super::wire::{Header, Kind, put_header, read_header};

/// The start of every learner request, after its header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LearnerHeader {
    /// The message's header.
    pub header: Header,
    /// The learner process's token.
    pub token: u64,
}

/// A batch request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleAsk {
    /// Transitions wanted.
    pub batch_size: u32,
    /// Milliseconds the bridge may wait for the replay's answer.
    pub wait_ms: u32,
}

/// Most milliseconds a sample request may ask the bridge to wait.
pub const MAX_WAIT_MS: u32 = 5_000;
/// Bytes of one transition in a packed batch (before compression).
const BATCH_ITEM_BYTES: usize = 2 * OBS_BYTES + MASK_WORDS * 8 + 2 + 3 * 4 + 4 + 8;

fn start(kind: Kind, fingerprint: u64, token: u64, capacity: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(super::wire::HEADER_BYTES + 8 + capacity);
    put_header(&mut out, Header { kind, fingerprint });
    out.extend_from_slice(&token.to_le_bytes());
    out
}

/// Reads the header of a learner request of `kind`, leaving `r` at its body.
pub fn decode_learner_header(r: &mut LeReader<'_>, kind: Kind) -> anyhow::Result<LearnerHeader> {
    let header = read_header(r, kind)?;
    Ok(LearnerHeader {
        header,
        token: r.u64()?,
    })
}

/// Encodes a sample request.
pub fn encode_sample(fingerprint: u64, token: u64, ask: SampleAsk) -> Vec<u8> {
    let mut out = start(Kind::Sample, fingerprint, token, 8);
    out.extend_from_slice(&ask.batch_size.to_le_bytes());
    out.extend_from_slice(&ask.wait_ms.to_le_bytes());
    out
}

/// Decodes a sample request's body; `max_batch` is the replay's largest batch.
pub fn decode_sample(r: &mut LeReader<'_>, max_batch: usize) -> anyhow::Result<SampleAsk> {
    let ask = SampleAsk {
        batch_size: r.u32()?,
        wait_ms: r.u32()?,
    };
    r.finish()?;
    ensure!(
        ask.batch_size >= 1 && ask.batch_size as usize <= max_batch,
        "batch of {} (1..={max_batch}, the replay's service.max_batch)",
        ask.batch_size
    );
    ensure!(
        ask.wait_ms <= MAX_WAIT_MS,
        "sample wait of {} ms (at most {MAX_WAIT_MS})",
        ask.wait_ms
    );
    Ok(ask)
}

/// Encodes priority updates.
pub fn encode_priorities(
    fingerprint: u64,
    token: u64,
    keys: &[SampleKey],
    priorities: &[f32],
) -> Vec<u8> {
    let mut out = start(Kind::Priorities, fingerprint, token, 4 + keys.len() * 16);
    out.extend_from_slice(&(keys.len() as u32).to_le_bytes());
    for (key, priority) in keys.iter().zip(priorities) {
        out.extend_from_slice(&key.slot.to_le_bytes());
        out.extend_from_slice(&key.generation.to_le_bytes());
        out.extend_from_slice(&priority.to_le_bytes());
    }
    out
}

/// Decodes priority updates: at most `max_batch`, slots below `capacity`, finite
/// non-negative priorities.
pub fn decode_priorities(
    r: &mut LeReader<'_>,
    max_batch: usize,
    capacity: usize,
) -> anyhow::Result<(Vec<SampleKey>, Vec<f32>)> {
    let n = r.u32()? as usize;
    ensure!(n <= max_batch, "{n} priority updates (at most {max_batch})");
    let (mut keys, mut priorities) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let key = SampleKey {
            slot: r.u32()?,
            generation: r.u64()?,
        };
        let priority = r.f32()?;
        ensure!(
            (key.slot as usize) < capacity,
            "update {i}: slot {} outside the replay's capacity {capacity}",
            key.slot
        );
        ensure!(
            priority.is_finite() && priority >= 0.0,
            "update {i}: priority {priority} (finite, >= 0)"
        );
        keys.push(key);
        priorities.push(priority);
    }
    r.finish()?;
    Ok((keys, priorities))
}

/// Encodes a weights publish: the blob of [`unload_learner::PolicyWeights`].
pub fn encode_publish(fingerprint: u64, token: u64, weights: &[u8]) -> Vec<u8> {
    let mut out = start(Kind::Publish, fingerprint, token, weights.len());
    out.extend_from_slice(weights);
    out
}

/// Encodes a sampled batch (the answer to a sample request).
pub fn encode_batch(batch: &Batch, lz4: bool) -> Vec<u8> {
    let n = batch.len();
    let mut body = Vec::with_capacity(n * BATCH_ITEM_BYTES);
    body.extend_from_slice(&batch.obs);
    body.extend_from_slice(&batch.next_obs);
    batch
        .next_mask
        .iter()
        .for_each(|w| body.extend_from_slice(&w.to_le_bytes()));
    batch
        .actions
        .iter()
        .for_each(|a| body.extend_from_slice(&a.to_le_bytes()));
    for values in [&batch.rewards, &batch.discounts, &batch.weights] {
        values
            .iter()
            .for_each(|v| body.extend_from_slice(&v.to_le_bytes()));
    }
    for key in &batch.keys {
        body.extend_from_slice(&key.slot.to_le_bytes());
        body.extend_from_slice(&key.generation.to_le_bytes());
    }
    let body = if lz4 {
        lz4_flex::block::compress(&body)
    } else {
        body
    };
    let mut out = Vec::with_capacity(29 + body.len());
    out.extend_from_slice(&(n as u32).to_le_bytes());
    out.extend_from_slice(&batch.progress.inserts.to_le_bytes());
    out.extend_from_slice(&batch.progress.episodes.to_le_bytes());
    out.push(u8::from(lz4));
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// Decodes a batch answer into `out` (its buffers reused): exactly `batch_size`
/// transitions, valid actions, finite rewards, discounts and weights.
pub fn decode_batch(bytes: &[u8], batch_size: usize, out: &mut Batch) -> anyhow::Result<()> {
    let mut r = LeReader::new(bytes);
    let n = r.u32()? as usize;
    ensure!(n == batch_size, "a batch of {n}, asked for {batch_size}");
    out.progress = ReplayProgress {
        inserts: r.u64()?,
        episodes: r.u64()?,
    };
    let lz4 = match r.u8()? {
        0 => false,
        1 => true,
        other => bail!("batch codec {other}, expected 0 (none) or 1 (lz4)"),
    };
    let len = r.u32()? as usize;
    let body = r.take(len)?;
    r.finish()?;
    let limit = n * BATCH_ITEM_BYTES;
    let unpacked;
    let body = if lz4 {
        ensure!(len <= limit, "compressed batch of {len} bytes for {n}");
        let mut buffer = vec![0u8; limit];
        let got = lz4_flex::block::decompress_into(body, &mut buffer)
            .map_err(|e| anyhow::anyhow!("lz4: {e}"))?;
        buffer.truncate(got);
        unpacked = buffer;
        &unpacked[..]
    } else {
        body
    };
    ensure!(
        body.len() == limit,
        "batch body of {} bytes, {n} transitions take {limit}",
        body.len()
    );
    let mut r = LeReader::new(body);
    out.obs.clear();
    out.obs.extend_from_slice(r.take(n * OBS_BYTES)?);
    out.next_obs.clear();
    out.next_obs.extend_from_slice(r.take(n * OBS_BYTES)?);
    out.next_mask.clear();
    for _ in 0..n * MASK_WORDS {
        out.next_mask.push(r.u64()?);
    }
    out.actions.clear();
    for i in 0..n {
        let action = r.u16()?;
        ensure!(
            usize::from(action) < NUM_ACTIONS,
            "transition {i}: action {action}"
        );
        out.actions.push(action);
    }
    for (name, values) in [
        ("reward", &mut out.rewards),
        ("discount", &mut out.discounts),
        ("weight", &mut out.weights),
    ] {
        values.clear();
        for i in 0..n {
            let v = r.f32()?;
            ensure!(v.is_finite(), "transition {i}: {name} {v}");
            values.push(v);
        }
    }
    out.keys.clear();
    for _ in 0..n {
        out.keys.push(SampleKey {
            slot: r.u32()?,
            generation: r.u64()?,
        });
    }
    r.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(n: usize) -> Batch {
        Batch {
            obs: (0..n * OBS_BYTES).map(|i| (i % 7) as u8).collect(),
            next_obs: (0..n * OBS_BYTES).map(|i| (i % 5) as u8).collect(),
            next_mask: vec![u64::MAX; n * MASK_WORDS],
            actions: (0..n as u16).collect(),
            rewards: vec![0.5; n],
            discounts: vec![1.0; n],
            weights: vec![0.25; n],
            keys: (0..n as u32)
                .map(|slot| SampleKey {
                    slot,
                    generation: 9,
                })
                .collect(),
            progress: ReplayProgress {
                inserts: 11,
                episodes: 2,
            },
        }
    }

    #[test]
    fn batches_round_trip_and_every_truncation_is_an_error() {
        for lz4 in [false, true] {
            let bytes = encode_batch(&batch(3), lz4);
            let mut back = Batch::default();
            decode_batch(&bytes, 3, &mut back).unwrap();
            assert_eq!(back, batch(3));
            assert!(decode_batch(&bytes, 4, &mut back).is_err());
            for cut in (0..bytes.len()).step_by(997) {
                assert!(decode_batch(&bytes[..cut], 3, &mut back).is_err());
            }
        }
        let mut bad = batch(1);
        bad.weights[0] = f32::NAN;
        let error = decode_batch(&encode_batch(&bad, true), 1, &mut Batch::default());
        assert!(format!("{:#}", error.unwrap_err()).contains("weight"));
    }

    #[test]
    fn requests_are_checked() {
        let ask = SampleAsk {
            batch_size: 8,
            wait_ms: 50,
        };
        let bytes = encode_sample(5, 7, ask);
        let mut r = LeReader::new(&bytes);
        let head = decode_learner_header(&mut r, Kind::Sample).unwrap();
        assert_eq!((head.header.fingerprint, head.token), (5, 7));
        assert_eq!(decode_sample(&mut r, 64).unwrap(), ask);
        let mut r = LeReader::new(&bytes);
        decode_learner_header(&mut r, Kind::Sample).unwrap();
        assert!(decode_sample(&mut r, 4).is_err(), "a batch above max_batch");

        let keys = [SampleKey {
            slot: 3,
            generation: 1,
        }];
        let bytes = encode_priorities(5, 7, &keys, &[0.5]);
        let mut r = LeReader::new(&bytes);
        decode_learner_header(&mut r, Kind::Priorities).unwrap();
        assert_eq!(
            decode_priorities(&mut r, 64, 10).unwrap(),
            (keys.to_vec(), vec![0.5])
        );
        for (priority, capacity) in [(f32::NAN, 10), (-1.0, 10), (0.5, 3)] {
            let bytes = encode_priorities(5, 7, &keys, &[priority]);
            let mut r = LeReader::new(&bytes);
            decode_learner_header(&mut r, Kind::Priorities).unwrap();
            assert!(decode_priorities(&mut r, 64, capacity).is_err());
        }
    }
}
