//! What travels between a remote actor and the head's bridge over Zenoh: every
//! message starts with a [`Header`] (magic, wire version, kind, config fingerprint),
//! all integers little-endian. A receiver checks every length, the version, the
//! fingerprint and each transition ([`Transition::check`]) and answers a bad message
//! with a [`Refusal`]; nothing a peer sends can panic it.
//!
//! Transitions of one chunk are packed one after the other; a transition whose `obs`
//! equals the previous transition's `next_obs` (consecutive steps of an episode) omits
//! it, which halves the bytes of a chunk of several steps. The packed bytes are then
//! optionally lz4-compressed (`unload bench transport` measures whether that pays).

use anyhow::{Context, bail, ensure};
use unload_replay::{LeReader, MASK_WORDS, OBS_BYTES, Transition, WorkspaceMask};

/// First bytes of every message.
pub const MAGIC: [u8; 4] = *b"UNLZ";
/// Wire format version; a peer with another is refused.
pub const WIRE_VERSION: u16 = 1;
/// Bytes of a [`Header`].
pub const HEADER_BYTES: usize = 16;
/// Most transitions in one chunk message.
pub const MAX_CHUNK: usize = 1024;
/// Most bytes of an advertised metrics address.
pub const MAX_ADDRESS: usize = 256;
/// The most an lz4 block expands (a sequence of `n` bytes holds at most `255 n` bytes).
const LZ4_MAX_RATIO: usize = 255;
/// Bytes of one packed transition with both frames.
pub const PACKED_BYTES: usize = 1 + 2 * OBS_BYTES + MASK_WORDS * 8 + 4 * 3 + 2 * 2 + 4 + 8 * 2;

/// What a message is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub enum Kind {
    /// A remote actor announces itself ([`Hello`]).
    Hello = 1,
    /// A chunk of transitions ([`ChunkHeader`] + packed transitions).
    Chunk = 2,
    /// A request for weights newer than a version ([`WeightsRequest`]).
    Weights = 3,
    /// A remote learner asks for a batch (`learner_wire`).
    Sample = 4,
    /// A remote learner's priority updates (`learner_wire`).
    Priorities = 5,
    /// A remote learner publishes weights (`learner_wire`).
    Publish = 6,
}

/// The start of every message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// What follows.
    pub kind: Kind,
    /// `config_fingerprint` of the sender's replay config.
    pub fingerprint: u64,
}

/// Why the bridge refused a message: the first byte of its error reply, then a text.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Refusal {
    /// The sender's config fingerprint differs from the head's (fatal for the sender).
    ConfigMismatch = 1,
    /// Another live remote actor has this id (retry after the head's actor timeout).
    DuplicateId = 2,
    /// The message could not be parsed or holds invalid values.
    Malformed = 3,
    /// The bridge does not know this actor (it restarted or dropped it): say hello again.
    UnknownActor = 4,
    /// The bridge could not reach the replay service.
    ReplayUnavailable = 5,
    /// Another live remote learner is connected (one at a time).
    LearnerTaken = 6,
    /// A chunk came after a gap (a chunk before it was lost on the way): say hello
    /// again and resend from the first chunk not answered.
    OutOfOrder = 7,
}

impl Refusal {
    /// The `reason` label of `bridge_refused_total`.
    pub fn label(self) -> &'static str {
        match self {
            Self::ConfigMismatch => "config_mismatch",
            Self::DuplicateId => "duplicate_id",
            Self::Malformed => "malformed",
            Self::UnknownActor => "unknown_actor",
            Self::ReplayUnavailable => "replay_unavailable",
            Self::LearnerTaken => "learner_taken",
            Self::OutOfOrder => "out_of_order",
        }
    }

    /// Error reply bytes: this code, then `why`.
    pub fn reply(self, why: &str) -> Vec<u8> {
        let mut out = vec![self as u8];
        out.extend_from_slice(why.as_bytes());
        out
    }

    /// Parses an error reply into its refusal (None if unknown) and text.
    pub fn parse(bytes: &[u8]) -> (Option<Self>, String) {
        let code = bytes.first().copied().unwrap_or(0);
        let text = String::from_utf8_lossy(bytes.get(1..).unwrap_or_default()).into_owned();
        let refusal = [
            Self::ConfigMismatch,
            Self::DuplicateId,
            Self::Malformed,
            Self::UnknownActor,
            Self::ReplayUnavailable,
            Self::LearnerTaken,
            Self::OutOfOrder,
        ]
        .into_iter()
        .find(|r| *r as u8 == code);
        (refusal, text)
    }
}

/// A remote actor's announcement: who it is and where it serves metrics.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Hello {
    /// The actor id (unique among the run's actors).
    pub actor_id: u32,
    /// Random token of this actor process: tells a restarted actor from a live one.
    pub token: u64,
    /// Sequence number of the next transition it will send.
    pub next_seq: u64,
    /// `HOST:PORT` of its `/metrics` (empty: none).
    pub metrics: String,
}

/// What precedes the packed transitions of a chunk.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkHeader {
    /// The sending actor.
    pub actor_id: u32,
    /// Its token (as in its [`Hello`]).
    pub token: u64,
    /// Sequence number of the chunk's first transition.
    pub seq: u64,
    /// Transitions in the chunk.
    pub count: u32,
    /// Whether the packed bytes are lz4-compressed.
    pub lz4: bool,
}

/// A remote actor's request for weights.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WeightsRequest {
    /// The version it has (`u64::MAX`: none).
    pub have: u64,
    /// fp32 values instead of bf16.
    pub fp32: bool,
}

/// Appends `header` to `out`.
pub fn put_header(out: &mut Vec<u8>, header: Header) {
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    out.extend_from_slice(&(header.kind as u16).to_le_bytes());
    out.extend_from_slice(&header.fingerprint.to_le_bytes());
}

/// Reads and checks a [`Header`] of kind `kind`.
pub fn read_header(r: &mut LeReader, kind: Kind) -> anyhow::Result<Header> {
    ensure!(r.take(4)? == MAGIC, "not an unload message (bad magic)");
    let version = r.u16()?;
    ensure!(
        version == WIRE_VERSION,
        "wire version {version}, this build speaks {WIRE_VERSION}"
    );
    let got = r.u16()?;
    ensure!(
        got == kind as u16,
        "message kind {got}, expected {}",
        kind as u16
    );
    Ok(Header {
        kind,
        fingerprint: r.u64()?,
    })
}

/// Encodes a hello.
pub fn encode_hello(fingerprint: u64, hello: &Hello) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + 24 + hello.metrics.len());
    put_header(
        &mut out,
        Header {
            kind: Kind::Hello,
            fingerprint,
        },
    );
    out.extend_from_slice(&hello.actor_id.to_le_bytes());
    out.extend_from_slice(&hello.token.to_le_bytes());
    out.extend_from_slice(&hello.next_seq.to_le_bytes());
    let metrics = &hello.metrics.as_bytes()[..hello.metrics.len().min(MAX_ADDRESS)];
    out.extend_from_slice(&(metrics.len() as u16).to_le_bytes());
    out.extend_from_slice(metrics);
    out
}

/// Decodes a hello.
pub fn decode_hello(bytes: &[u8]) -> anyhow::Result<(Header, Hello)> {
    let mut r = LeReader::new(bytes);
    let header = read_header(&mut r, Kind::Hello)?;
    let (actor_id, token, next_seq) = (r.u32()?, r.u64()?, r.u64()?);
    let len = usize::from(r.u16()?);
    ensure!(len <= MAX_ADDRESS, "metrics address of {len} bytes");
    let metrics = std::str::from_utf8(r.take(len)?)
        .context("metrics address is not UTF-8")?
        .to_string();
    r.finish()?;
    Ok((
        header,
        Hello {
            actor_id,
            token,
            next_seq,
            metrics,
        },
    ))
}

/// Encodes a weights request.
pub fn encode_weights_request(fingerprint: u64, request: WeightsRequest) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + 9);
    put_header(
        &mut out,
        Header {
            kind: Kind::Weights,
            fingerprint,
        },
    );
    out.extend_from_slice(&request.have.to_le_bytes());
    out.push(u8::from(request.fp32));
    out
}

/// Decodes a weights request.
pub fn decode_weights_request(bytes: &[u8]) -> anyhow::Result<(Header, WeightsRequest)> {
    let mut r = LeReader::new(bytes);
    let header = read_header(&mut r, Kind::Weights)?;
    let have = r.u64()?;
    let fp32 = match r.u8()? {
        0 => false,
        1 => true,
        other => bail!("weights precision flag {other}, expected 0 (bf16) or 1 (fp32)"),
    };
    r.finish()?;
    Ok((header, WeightsRequest { have, fp32 }))
}

/// Encodes a chunk of `transitions` from `actor_id` (the chunk header's count and
/// sequence number come from the arguments).
pub fn encode_chunk(
    fingerprint: u64,
    token: u64,
    seq: u64,
    transitions: &[Transition],
    lz4: bool,
) -> Vec<u8> {
    let packed = pack(transitions);
    let body = if lz4 {
        lz4_flex::block::compress(&packed)
    } else {
        packed
    };
    let mut out = Vec::with_capacity(HEADER_BYTES + 29 + body.len());
    put_header(
        &mut out,
        Header {
            kind: Kind::Chunk,
            fingerprint,
        },
    );
    let actor_id = transitions.first().map_or(0, |t| t.actor_id);
    out.extend_from_slice(&actor_id.to_le_bytes());
    out.extend_from_slice(&token.to_le_bytes());
    out.extend_from_slice(&seq.to_le_bytes());
    out.extend_from_slice(&(transitions.len() as u32).to_le_bytes());
    out.push(u8::from(lz4));
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// Reads a chunk's header, leaving the reader at its body (for [`decode_chunk_body`]).
pub fn decode_chunk_header(r: &mut LeReader<'_>) -> anyhow::Result<(Header, ChunkHeader)> {
    let header = read_header(r, Kind::Chunk)?;
    let (actor_id, token, seq, count) = (r.u32()?, r.u64()?, r.u64()?, r.u32()?);
    ensure!(
        count > 0 && count as usize <= MAX_CHUNK,
        "chunk of {count} transitions (1..={MAX_CHUNK})"
    );
    let lz4 = match r.u8()? {
        0 => false,
        1 => true,
        other => bail!("chunk codec {other}, expected 0 (none) or 1 (lz4)"),
    };
    Ok((
        header,
        ChunkHeader {
            actor_id,
            token,
            seq,
            count,
            lz4,
        },
    ))
}

/// Decodes the body of a chunk whose header `chunk` was read, checking every
/// transition ([`Transition::check`]) and that it comes from `chunk.actor_id`.
pub fn decode_chunk_body(
    r: &mut LeReader<'_>,
    chunk: &ChunkHeader,
) -> anyhow::Result<Vec<Transition>> {
    let len = r.u32()? as usize;
    let body = r.take(len)?;
    r.finish()?;
    let limit = chunk.count as usize * PACKED_BYTES;
    let packed = if chunk.lz4 {
        ensure!(
            len <= limit,
            "compressed chunk of {len} bytes for {} transitions",
            chunk.count
        );
        // No lz4 block expands more than 255-fold: a short message cannot make the
        // receiver allocate the largest chunk.
        let mut out = vec![0u8; limit.min(len.saturating_mul(LZ4_MAX_RATIO))];
        let n = lz4_flex::block::decompress_into(body, &mut out)
            .map_err(|e| anyhow::anyhow!("lz4: {e}"))?;
        out.truncate(n);
        out
    } else {
        body.to_vec()
    };
    let transitions = unpack(&packed, chunk.count as usize)?;
    for t in &transitions {
        ensure!(
            t.actor_id == chunk.actor_id,
            "chunk of actor {} holds a transition of actor {}",
            chunk.actor_id,
            t.actor_id
        );
        t.check()?;
    }
    Ok(transitions)
}

/// Packs transitions, omitting an `obs` equal to the previous `next_obs`.
pub fn pack(transitions: &[Transition]) -> Vec<u8> {
    let mut out = Vec::with_capacity(transitions.len() * PACKED_BYTES);
    let mut previous: Option<&Transition> = None;
    for t in transitions {
        let shared = previous.is_some_and(|p| p.next_obs == t.obs);
        out.push(u8::from(shared));
        if !shared {
            out.extend_from_slice(&t.obs);
        }
        out.extend_from_slice(&t.next_obs);
        for word in t.next_mask.0 {
            out.extend_from_slice(&word.to_le_bytes());
        }
        for v in [t.reward, t.discount, t.priority] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&t.action.to_le_bytes());
        out.extend_from_slice(&t.step.to_le_bytes());
        out.extend_from_slice(&t.actor_id.to_le_bytes());
        out.extend_from_slice(&t.episode_id.to_le_bytes());
        out.extend_from_slice(&t.weight_version.to_le_bytes());
        previous = Some(t);
    }
    out
}

/// Unpacks exactly `count` transitions from `bytes` (values not yet checked).
pub fn unpack(bytes: &[u8], count: usize) -> anyhow::Result<Vec<Transition>> {
    let mut r = LeReader::new(bytes);
    let mut out: Vec<Transition> = Vec::with_capacity(count);
    for i in 0..count {
        let obs: [u8; OBS_BYTES] = match r.u8()? {
            0 => r.take(OBS_BYTES)?.try_into()?,
            1 => {
                let previous = out
                    .last()
                    .with_context(|| "the first transition of a chunk cannot share its obs")?;
                previous.next_obs
            }
            other => bail!("transition {i}: flag {other}, expected 0 or 1"),
        };
        let next_obs: [u8; OBS_BYTES] = r.take(OBS_BYTES)?.try_into()?;
        let mut mask = [0u64; MASK_WORDS];
        for word in &mut mask {
            *word = r.u64()?;
        }
        out.push(Transition {
            obs,
            next_obs,
            next_mask: WorkspaceMask(mask),
            reward: r.f32()?,
            discount: r.f32()?,
            priority: r.f32()?,
            action: r.u16()?,
            step: r.u16()?,
            actor_id: r.u32()?,
            episode_id: r.u64()?,
            weight_version: r.u64()?,
        });
    }
    r.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(n: usize) -> Vec<Transition> {
        let frame = |k: usize| {
            let mut f = [0u8; OBS_BYTES];
            f.iter_mut()
                .enumerate()
                .for_each(|(i, b)| *b = ((i * 7 + k * 13) % 251) as u8);
            f
        };
        (0..n)
            .map(|k| Transition {
                obs: frame(k),
                next_obs: frame(k + 1),
                next_mask: WorkspaceMask([k as u64; MASK_WORDS]),
                reward: k as f32,
                discount: 1.0,
                priority: f32::NAN,
                action: k as u16,
                step: k as u16,
                actor_id: 7,
                episode_id: 3,
                weight_version: 9,
            })
            .collect()
    }

    fn round_trip(lz4: bool) {
        let ts = episode(4);
        let bytes = encode_chunk(5, 11, 40, &ts, lz4);
        let mut r = LeReader::new(&bytes);
        let (header, chunk) = decode_chunk_header(&mut r).unwrap();
        assert_eq!(header.fingerprint, 5);
        assert_eq!(
            (chunk.actor_id, chunk.token, chunk.seq, chunk.count),
            (7, 11, 40, 4)
        );
        let back = decode_chunk_body(&mut r, &chunk).unwrap();
        assert_eq!(back.len(), 4);
        for (a, b) in ts.iter().zip(&back) {
            assert_eq!(a.obs, b.obs);
            assert_eq!(a.next_obs, b.next_obs);
            assert_eq!(
                (a.action, a.reward, a.episode_id),
                (b.action, b.reward, b.episode_id)
            );
            assert!(b.priority.is_nan());
        }
    }

    #[test]
    fn chunks_round_trip_with_and_without_lz4() {
        round_trip(false);
        round_trip(true);
    }

    #[test]
    fn consecutive_steps_share_their_frame() {
        assert!(pack(&episode(4)).len() < 3 * PACKED_BYTES);
    }

    #[test]
    fn every_truncation_and_bad_value_is_an_error() {
        let bytes = encode_chunk(5, 11, 40, &episode(2), false);
        for cut in 0..bytes.len() {
            let mut r = LeReader::new(&bytes[..cut]);
            let ok = decode_chunk_header(&mut r).and_then(|(_, c)| decode_chunk_body(&mut r, &c));
            assert!(ok.is_err(), "truncated at {cut} was accepted");
        }
        let mut bad = episode(1);
        bad[0].reward = f32::INFINITY;
        let bytes = encode_chunk(5, 11, 0, &bad, true);
        let mut r = LeReader::new(&bytes);
        let (_, c) = decode_chunk_header(&mut r).unwrap();
        let error = decode_chunk_body(&mut r, &c).unwrap_err();
        assert!(format!("{error:#}").contains("reward"), "{error:#}");
        let garbage = vec![0xAB; 300];
        assert!(decode_chunk_header(&mut LeReader::new(&garbage)).is_err());
        assert!(decode_hello(&garbage).is_err());
    }

    #[test]
    fn hellos_round_trip() {
        let hello = Hello {
            actor_id: 100,
            token: 42,
            next_seq: 17,
            metrics: "10.0.0.5:9100".into(),
        };
        let (header, back) = decode_hello(&encode_hello(9, &hello)).unwrap();
        assert_eq!((header.fingerprint, back), (9, hello));
    }
}
