//! A remote learner's requests to the head's bridge ([`LearnerRequest`]: sample,
//! priorities, publish, each with the learner's process token, so the bridge tells
//! two learners apart) and the head's answer to a sample: empty (no batch yet) or a
//! [`Batch`], its arrays packed one after the other and optionally lz4-compressed.

use std::borrow::Cow;

use unload_networks::{NetworkConfig, PolicyWeights};
use unload_replay::{
    Batch, LeReader, MASK_WORDS, NUM_ACTIONS, OBS_BYTES, ReplayProgress, SampleKey,
};

use super::envelope::{Kind, flag, lz4_unpack, open, start};
use super::refusal::DecodeError;

/// Most milliseconds a sample request may ask the bridge to wait.
pub const MAX_WAIT_MS: u32 = 5_000;
/// Bytes of one transition in a packed batch (before compression).
const BATCH_ITEM_BYTES: usize = 2 * OBS_BYTES + MASK_WORDS * 8 + 2 + 3 * 4 + 4 + 8;
/// Bytes before the body of a batch answer: count, progress (2 x u64), lz4 flag, length.
const BATCH_HEAD_BYTES: usize = 4 + 2 * 8 + 1 + 4;

/// The most bytes [`encode_batch`] writes for `batch_size` transitions: lz4's worst
/// case on incompressible frames included.
pub fn batch_answer_bytes(batch_size: usize) -> usize {
    let body = batch_size * BATCH_ITEM_BYTES;
    BATCH_HEAD_BYTES + body + body / 255 + 16
}

/// A request of the remote learner whose process token is `token`.
#[derive(Clone, Debug, PartialEq)]
pub struct LearnerRequest<'a> {
    /// The learner process's token (one learner holds the bridge's slot at a time).
    pub token: u64,
    /// What it asks.
    pub message: LearnerMessage<'a>,
}

/// What a remote learner asks.
#[derive(Clone, Debug, PartialEq)]
pub enum LearnerMessage<'a> {
    /// A batch from the replay (service `learner/sample`).
    Sample(SampleAsk),
    /// New priorities of sampled transitions (service `learner/priorities`).
    Priorities {
        /// The sampled transitions.
        keys: Cow<'a, [SampleKey]>,
        /// Their new priorities, within [0, `MAX_PRIORITY`].
        priorities: Cow<'a, [f32]>,
    },
    /// Its newest weights, a [`PolicyWeights`] blob read by [`published_weights`]
    /// (service `learner/publish`).
    Publish(&'a [u8]),
}

/// A batch request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleAsk {
    /// Transitions wanted.
    pub batch_size: u32,
    /// Milliseconds the bridge may wait for the replay's answer.
    pub wait_ms: u32,
}

/// What the receiver's replay takes: requests beyond it are malformed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LearnerLimits {
    /// The receiver's config fingerprint.
    pub fingerprint: u64,
    /// The largest batch (the replay's `service.max_batch`).
    pub max_batch: usize,
    /// Slots of the replay (`replay.capacity`): a key's slot is below it.
    pub capacity: usize,
}

impl LearnerMessage<'_> {
    /// The bridge service it goes to, under `learner/`.
    pub fn service(&self) -> &'static str {
        match self {
            Self::Sample(_) => "sample",
            Self::Priorities { .. } => "priorities",
            Self::Publish(_) => "publish",
        }
    }
}

impl<'a> LearnerRequest<'a> {
    /// The request's bytes, from a sender of config fingerprint `fingerprint`.
    pub fn encode(&self, fingerprint: u64) -> Vec<u8> {
        let (kind, body) = match &self.message {
            LearnerMessage::Sample(_) => (Kind::Sample, 8),
            LearnerMessage::Priorities { keys, .. } => (Kind::Priorities, 4 + keys.len() * 16),
            LearnerMessage::Publish(blob) => (Kind::Publish, blob.len()),
        };
        let mut out = start(kind, fingerprint, 8 + body);
        out.extend_from_slice(&self.token.to_le_bytes());
        match &self.message {
            LearnerMessage::Sample(ask) => {
                out.extend_from_slice(&ask.batch_size.to_le_bytes());
                out.extend_from_slice(&ask.wait_ms.to_le_bytes());
            }
            LearnerMessage::Priorities { keys, priorities } => {
                out.extend_from_slice(&(keys.len() as u32).to_le_bytes());
                for (key, priority) in keys.iter().zip(priorities.iter()) {
                    out.extend_from_slice(&key.slot.to_le_bytes());
                    out.extend_from_slice(&key.generation.to_le_bytes());
                    out.extend_from_slice(&priority.to_le_bytes());
                }
            }
            LearnerMessage::Publish(blob) => out.extend_from_slice(blob),
        }
        out
    }

    /// Decodes a request within `limits`: a batch of 1..=`max_batch`, a wait of at
    /// most [`MAX_WAIT_MS`], at most `max_batch` priorities, each within [0, 1e5] and
    /// for a slot below `capacity`.
    pub fn decode(bytes: &'a [u8], limits: &LearnerLimits) -> Result<Self, DecodeError> {
        let (kind, mut r) = open(bytes, limits.fingerprint)?;
        let token = r.u64()?;
        let message = match kind {
            Kind::Sample => LearnerMessage::Sample(sample(&mut r, limits.max_batch)?),
            Kind::Priorities => priorities(&mut r, limits)?,
            Kind::Publish => LearnerMessage::Publish(r.rest()),
            other => {
                return Err(DecodeError::Malformed(format!(
                    "a {other:?} message is a remote actor's, not a learner's"
                )));
            }
        };
        r.finish()?;
        Ok(Self { token, message })
    }
}

fn sample(r: &mut LeReader<'_>, max_batch: usize) -> Result<SampleAsk, DecodeError> {
    let ask = SampleAsk {
        batch_size: r.u32()?,
        wait_ms: r.u32()?,
    };
    if ask.batch_size < 1 || ask.batch_size as usize > max_batch {
        return Err(DecodeError::Malformed(format!(
            "batch of {} (1..={max_batch}, the replay's service.max_batch)",
            ask.batch_size
        )));
    }
    if ask.wait_ms > MAX_WAIT_MS {
        return Err(DecodeError::Malformed(format!(
            "sample wait of {} ms (at most {MAX_WAIT_MS})",
            ask.wait_ms
        )));
    }
    Ok(ask)
}

fn priorities<'a>(
    r: &mut LeReader<'_>,
    limits: &LearnerLimits,
) -> Result<LearnerMessage<'a>, DecodeError> {
    let n = r.u32()? as usize;
    if n > limits.max_batch {
        return Err(DecodeError::Malformed(format!(
            "{n} priority updates (at most {})",
            limits.max_batch
        )));
    }
    let (mut keys, mut priorities) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let key = SampleKey {
            slot: r.u32()?,
            generation: r.u64()?,
        };
        let priority = r.f32()?;
        if key.slot as usize >= limits.capacity {
            return Err(DecodeError::Malformed(format!(
                "update {i}: slot {} outside the replay's capacity {}",
                key.slot, limits.capacity
            )));
        }
        if !(0.0..=unload_replay::transition::MAX_PRIORITY).contains(&priority) {
            return Err(DecodeError::Malformed(format!(
                "update {i}: priority {priority} (within [0, 1e5], MAX_PRIORITY)"
            )));
        }
        keys.push(key);
        priorities.push(priority);
    }
    Ok(LearnerMessage::Priorities {
        keys: Cow::Owned(keys),
        priorities: Cow::Owned(priorities),
    })
}

/// The weights of a publish blob, checked to be of `network` with finite values.
pub fn published_weights(
    blob: &[u8],
    network: &NetworkConfig,
) -> Result<PolicyWeights, DecodeError> {
    let weights = PolicyWeights::from_bytes(blob)?;
    if weights.network != *network {
        return Err(DecodeError::Malformed(format!(
            "weights of network {:?}, the run's is {network:?}",
            weights.network
        )));
    }
    weights.validate()?;
    Ok(weights)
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
    let mut out = Vec::with_capacity(BATCH_HEAD_BYTES + body.len());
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
pub fn decode_batch(bytes: &[u8], batch_size: usize, out: &mut Batch) -> Result<(), DecodeError> {
    let mut r = LeReader::new(bytes);
    let n = r.u32()? as usize;
    if n != batch_size {
        return Err(DecodeError::Malformed(format!(
            "a batch of {n}, asked for {batch_size}"
        )));
    }
    out.progress = ReplayProgress {
        inserts: r.u64()?,
        episodes: r.u64()?,
    };
    let lz4 = flag(&mut r, "batch codec")?;
    let len = r.u32()? as usize;
    let body = r.take(len)?;
    r.finish()?;
    let limit = n * BATCH_ITEM_BYTES;
    let unpacked;
    let body = if lz4 {
        unpacked = lz4_unpack(body, limit)?;
        &unpacked[..]
    } else {
        body
    };
    if body.len() != limit {
        return Err(DecodeError::Malformed(format!(
            "batch body of {} bytes, {n} transitions take {limit}",
            body.len()
        )));
    }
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
        if usize::from(action) >= unload_replay::transition::MAX_CHANNELS * NUM_ACTIONS {
            return Err(DecodeError::Malformed(format!(
                "transition {i}: action {action}"
            )));
        }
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
            if !v.is_finite() {
                return Err(DecodeError::Malformed(format!(
                    "transition {i}: {name} {v}"
                )));
            }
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
    Ok(r.finish()?)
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
    fn a_batch_answer_never_exceeds_its_bound() {
        // Frames and masks of xorshift noise: what lz4 cannot shrink.
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let mut noise = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state as u8
        };
        for n in [1, 16] {
            let mut noisy = batch(n);
            noisy.obs.iter_mut().for_each(|b| *b = noise());
            noisy.next_obs.iter_mut().for_each(|b| *b = noise());
            noisy
                .next_mask
                .iter_mut()
                .for_each(|w| *w = u64::from(noise()) << 56 | u64::from(noise()));
            for lz4 in [false, true] {
                let bytes = encode_batch(&noisy, lz4).len();
                assert!(bytes <= batch_answer_bytes(n), "{n} {lz4}: {bytes}");
                assert!(
                    bytes + 2 * OBS_BYTES > batch_answer_bytes(n),
                    "{n} {lz4}: {bytes}"
                );
            }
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

    const LIMITS: LearnerLimits = LearnerLimits {
        fingerprint: 5,
        max_batch: 64,
        capacity: 10,
    };

    fn request(message: LearnerMessage<'_>) -> Vec<u8> {
        LearnerRequest { token: 7, message }.encode(5)
    }

    fn priorities(keys: &[SampleKey], priorities: &[f32]) -> Vec<u8> {
        request(LearnerMessage::Priorities {
            keys: keys.into(),
            priorities: priorities.into(),
        })
    }

    #[test]
    fn requests_round_trip_within_their_limits() {
        let keys = [SampleKey {
            slot: 3,
            generation: 1,
        }];
        let blob = [1u8, 2, 3];
        let requests = [
            LearnerMessage::Sample(SampleAsk {
                batch_size: 8,
                wait_ms: 50,
            }),
            LearnerMessage::Priorities {
                keys: keys[..].into(),
                priorities: vec![0.5].into(),
            },
            LearnerMessage::Publish(&blob),
        ];
        for message in requests {
            let bytes = request(message.clone());
            let back = LearnerRequest::decode(&bytes, &LIMITS).unwrap();
            assert_eq!((back.token, back.message), (7, message));
            let other_run = LearnerLimits {
                fingerprint: 6,
                ..LIMITS
            };
            assert_eq!(
                LearnerRequest::decode(&bytes, &other_run).unwrap_err(),
                DecodeError::ConfigMismatch { theirs: 5, ours: 6 }
            );
        }
    }

    #[test]
    fn requests_beyond_the_limits_are_malformed() {
        let ask = |batch_size, wait_ms| {
            request(LearnerMessage::Sample(SampleAsk {
                batch_size,
                wait_ms,
            }))
        };
        let key = |slot| SampleKey {
            slot,
            generation: 1,
        };
        let too_many = vec![key(0); 65];
        let bad = [
            ask(0, 10),
            ask(65, 10),
            ask(8, MAX_WAIT_MS + 1),
            priorities(&[key(0)], &[f32::NAN]),
            priorities(&[key(0)], &[-1.0]),
            priorities(&[key(0)], &[3.4e38]),
            priorities(&[key(10)], &[0.5]),
            priorities(&too_many, &vec![0.5; 65]),
        ];
        for bytes in bad {
            let error = LearnerRequest::decode(&bytes, &LIMITS).unwrap_err();
            assert_eq!(
                error.refusal(),
                super::super::refusal::Refusal::Malformed,
                "{error}"
            );
        }
        let good = ask(8, 10);
        for cut in 0..good.len() {
            assert!(LearnerRequest::decode(&good[..cut], &LIMITS).is_err());
        }
    }
}
