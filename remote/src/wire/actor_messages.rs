//! A remote actor's messages to the head's bridge ([`ActorMessage`]): its hello, its
//! chunks of transitions and its weights requests.
//!
//! Transitions of one chunk are packed one after the other; a transition whose `obs`
//! equals the previous transition's `next_obs` (consecutive steps of an episode) omits
//! it, which halves the bytes of a chunk of several steps. The packed bytes are then
//! optionally lz4-compressed (`unload bench transport` measures whether that pays).

use std::borrow::Cow;

use unload_replay::{LeReader, MASK_WORDS, OBS_BYTES, Transition, WorkspaceMask};

use super::envelope::{Kind, flag, lz4_unpack, open, start};
use super::refusal::DecodeError;

/// Most transitions in one chunk message.
pub const MAX_CHUNK: usize = 1024;
/// Most bytes of an advertised metrics address.
const MAX_ADDRESS: usize = 256;
/// Bytes of one packed transition with both frames.
const PACKED_BYTES: usize = 1 + 2 * OBS_BYTES + MASK_WORDS * 8 + 4 * 3 + 2 * 2 + 4 + 8 * 2;
/// Bytes of a chunk's header fields and body length.
const CHUNK_HEADER_BYTES: usize = 4 + 8 + 8 + 4 + 1 + 4;

/// A message from a remote actor.
#[derive(Clone, Debug, PartialEq)]
pub enum ActorMessage<'a> {
    /// It announces itself (service `hello`).
    Hello(Hello),
    /// A chunk of its transitions (service `chunk`).
    Chunk(Chunk<'a>),
    /// It asks for weights newer than its own (service `weights`).
    WeightsRequest(WeightsRequest),
}

/// Whether `address` is `HOST:PORT`: a port number, and a host of letters, digits, dots
/// and dashes or a bracketed IPv6 address (what a scrape target may be, nothing a log
/// line or a URL could be bent with).
fn is_host_port(address: &str) -> bool {
    let Some((host, port)) = address.rsplit_once(':') else {
        return false;
    };
    let plain = |c: char| c.is_ascii_alphanumeric() || c == '.' || c == '-';
    let host_ok = match host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
        Some(v6) => v6.parse::<std::net::Ipv6Addr>().is_ok(),
        None => !host.is_empty() && host.chars().all(plain),
    };
    host_ok && port.parse::<u16>().is_ok()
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

/// A chunk: its header, read and checked, and its packed transitions, read by
/// [`Chunk::transitions`] (the bridge routes a chunk by its header and leaves the
/// body to the actor's own forwarder thread).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Chunk<'a> {
    /// Who sent it, from where in its stream, how many.
    pub header: ChunkHeader,
    /// The packed (and maybe compressed) transitions.
    body: Cow<'a, [u8]>,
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
    /// Transitions in the chunk (1..=[`MAX_CHUNK`]).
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

impl ActorMessage<'_> {
    /// The message's bytes, from a sender of config fingerprint `fingerprint`.
    pub fn encode(&self, fingerprint: u64) -> Vec<u8> {
        match self {
            Self::Hello(hello) => {
                let metrics = &hello.metrics.as_bytes()[..hello.metrics.len().min(MAX_ADDRESS)];
                let mut out = start(Kind::Hello, fingerprint, 22 + metrics.len());
                out.extend_from_slice(&hello.actor_id.to_le_bytes());
                out.extend_from_slice(&hello.token.to_le_bytes());
                out.extend_from_slice(&hello.next_seq.to_le_bytes());
                out.extend_from_slice(&(metrics.len() as u16).to_le_bytes());
                out.extend_from_slice(metrics);
                out
            }
            Self::Chunk(chunk) => {
                let h = &chunk.header;
                let mut out = start(
                    Kind::Chunk,
                    fingerprint,
                    CHUNK_HEADER_BYTES + chunk.body.len(),
                );
                out.extend_from_slice(&h.actor_id.to_le_bytes());
                out.extend_from_slice(&h.token.to_le_bytes());
                out.extend_from_slice(&h.seq.to_le_bytes());
                out.extend_from_slice(&h.count.to_le_bytes());
                out.push(u8::from(h.lz4));
                out.extend_from_slice(&(chunk.body.len() as u32).to_le_bytes());
                out.extend_from_slice(&chunk.body);
                out
            }
            Self::WeightsRequest(request) => {
                let mut out = start(Kind::Weights, fingerprint, 9);
                out.extend_from_slice(&request.have.to_le_bytes());
                out.push(u8::from(request.fp32));
                out
            }
        }
    }
}

impl<'a> ActorMessage<'a> {
    /// Decodes a message for a receiver of config fingerprint `fingerprint`. A chunk's
    /// transitions are checked by [`Chunk::transitions`].
    pub fn decode(bytes: &'a [u8], fingerprint: u64) -> Result<Self, DecodeError> {
        let (kind, mut r) = open(bytes, fingerprint)?;
        let message = match kind {
            Kind::Hello => {
                let (actor_id, token, next_seq) = (r.u32()?, r.u64()?, r.u64()?);
                let len = usize::from(r.u16()?);
                if len > MAX_ADDRESS {
                    return Err(DecodeError::Malformed(format!(
                        "metrics address of {len} bytes"
                    )));
                }
                let metrics = std::str::from_utf8(r.take(len)?)
                    .map_err(|_| DecodeError::Malformed("metrics address is not UTF-8".into()))?
                    .to_string();
                if !(metrics.is_empty() || is_host_port(&metrics)) {
                    // Debug-quoted: a peer's newline cannot forge a log line.
                    return Err(DecodeError::Malformed(format!(
                        "metrics address {metrics:?} is not HOST:PORT"
                    )));
                }
                Self::Hello(Hello {
                    actor_id,
                    token,
                    next_seq,
                    metrics,
                })
            }
            Kind::Chunk => {
                let (actor_id, token, seq, count) = (r.u32()?, r.u64()?, r.u64()?, r.u32()?);
                if count == 0 || count as usize > MAX_CHUNK {
                    return Err(DecodeError::Malformed(format!(
                        "chunk of {count} transitions (1..={MAX_CHUNK})"
                    )));
                }
                let lz4 = flag(&mut r, "chunk codec")?;
                let len = r.u32()? as usize;
                let header = ChunkHeader {
                    actor_id,
                    token,
                    seq,
                    count,
                    lz4,
                };
                let body = Cow::Borrowed(r.take(len)?);
                Self::Chunk(Chunk { header, body })
            }
            Kind::Weights => Self::WeightsRequest(WeightsRequest {
                have: r.u64()?,
                fp32: flag(&mut r, "weights precision flag (1: fp32)")?,
            }),
            other => {
                return Err(DecodeError::Malformed(format!(
                    "a {other:?} message is a remote learner's, not an actor's"
                )));
            }
        };
        r.finish()?;
        Ok(message)
    }

    /// The bridge service it goes to.
    pub fn service(&self) -> &'static str {
        match self {
            Self::Hello(_) => "hello",
            Self::Chunk(_) => "chunk",
            Self::WeightsRequest(_) => "weights",
        }
    }

    /// The sender's actor id (a weights request names none).
    pub fn actor_id(&self) -> Option<u32> {
        match self {
            Self::Hello(hello) => Some(hello.actor_id),
            Self::Chunk(chunk) => Some(chunk.header.actor_id),
            Self::WeightsRequest(_) => None,
        }
    }

    /// The key (under [`crate::PREFIX`]) it is sent to: `actor/ID/hello`,
    /// `actor/ID/chunk` or `weights`; the head's access control lets a certificate
    /// send only under its own actor id.
    pub fn key(&self) -> String {
        match self.actor_id() {
            Some(id) => actor_key(id, self.service()),
            None => self.service().to_string(),
        }
    }
}

/// The key of actor `id`'s `service` (`hello` or `chunk`): `actor/ID/SERVICE` (`*`
/// for every id).
pub fn actor_key(id: impl std::fmt::Display, service: &str) -> String {
    format!("actor/{id}/{service}")
}

/// The actor id in a key `unload/actor/ID/SERVICE` (None: another key).
pub fn key_actor_id(key: &str) -> Option<u32> {
    let rest = key.strip_prefix(crate::PREFIX)?.strip_prefix("/actor/")?;
    let (id, _service) = rest.split_once('/')?;
    id.parse().ok()
}

impl ActorMessage<'_> {
    /// The most bytes a valid message to `service` ("hello", "chunk", "weights") can
    /// have (None: not an actor's service): a receiver refuses a larger one before it
    /// copies it.
    pub fn largest(service: &str) -> Option<usize> {
        let body = match service {
            "hello" => 22 + MAX_ADDRESS,
            // Compressed bodies larger than the packed ones are refused.
            "chunk" => CHUNK_HEADER_BYTES + MAX_CHUNK * PACKED_BYTES,
            "weights" => 9,
            _ => return None,
        };
        Some(super::envelope::HEADER_BYTES + body)
    }
}

impl Chunk<'static> {
    /// The chunk of `transitions` (one actor's, `seq` the first one's sequence number)
    /// from the process of `token`.
    pub fn pack(token: u64, seq: u64, transitions: &[Transition], lz4: bool) -> Self {
        let packed = pack(transitions);
        let body = if lz4 {
            lz4_flex::block::compress(&packed)
        } else {
            packed
        };
        let header = ChunkHeader {
            actor_id: transitions.first().map_or(0, |t| t.actor_id),
            token,
            seq,
            count: transitions.len() as u32,
            lz4,
        };
        Self {
            header,
            body: Cow::Owned(body),
        }
    }
}

impl Chunk<'_> {
    /// The chunk's transitions, each checked ([`Transition::check`]) and from the
    /// header's actor.
    pub fn transitions(&self) -> Result<Vec<Transition>, DecodeError> {
        let h = &self.header;
        let limit = h.count as usize * PACKED_BYTES;
        let unpacked;
        let packed: &[u8] = if h.lz4 {
            unpacked = lz4_unpack(&self.body, limit)?;
            &unpacked
        } else {
            &self.body
        };
        let transitions = unpack(packed, h.count as usize)?;
        for t in &transitions {
            if t.actor_id != h.actor_id {
                return Err(DecodeError::Malformed(format!(
                    "chunk of actor {} holds a transition of actor {}",
                    h.actor_id, t.actor_id
                )));
            }
            t.check()
                .map_err(|e| DecodeError::Malformed(e.to_string()))?;
        }
        Ok(transitions)
    }
}

/// Packs transitions, omitting an `obs` equal to the previous `next_obs`.
fn pack(transitions: &[Transition]) -> Vec<u8> {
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
fn unpack(bytes: &[u8], count: usize) -> Result<Vec<Transition>, DecodeError> {
    let mut r = LeReader::new(bytes);
    let mut out: Vec<Transition> = Vec::with_capacity(count);
    for i in 0..count {
        let obs: [u8; OBS_BYTES] = match r.u8()? {
            0 => r.array()?,
            1 => {
                let previous = out.last().ok_or_else(|| {
                    DecodeError::Malformed(
                        "the first transition of a chunk cannot share its obs".into(),
                    )
                })?;
                previous.next_obs
            }
            other => {
                return Err(DecodeError::Malformed(format!(
                    "transition {i}: flag {other}, expected 0 or 1"
                )));
            }
        };
        let next_obs: [u8; OBS_BYTES] = r.array()?;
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
    use super::super::refusal::Refusal;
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

    fn chunk_bytes(transitions: &[Transition], lz4: bool) -> Vec<u8> {
        ActorMessage::Chunk(Chunk::pack(11, 40, transitions, lz4)).encode(5)
    }

    fn transitions(bytes: &[u8]) -> Result<Vec<Transition>, DecodeError> {
        match ActorMessage::decode(bytes, 5)? {
            ActorMessage::Chunk(chunk) => chunk.transitions(),
            other => panic!("a {} message instead of a chunk", other.service()),
        }
    }

    #[test]
    fn chunks_round_trip_with_and_without_lz4() {
        for lz4 in [false, true] {
            let ts = episode(4);
            let bytes = chunk_bytes(&ts, lz4);
            let ActorMessage::Chunk(chunk) = ActorMessage::decode(&bytes, 5).unwrap() else {
                panic!("not a chunk");
            };
            let h = chunk.header;
            assert_eq!(
                (h.actor_id, h.token, h.seq, h.count, h.lz4),
                (7, 11, 40, 4, lz4)
            );
            let back = chunk.transitions().unwrap();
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
    }

    #[test]
    fn consecutive_steps_share_their_frame() {
        assert!(pack(&episode(4)).len() < 3 * PACKED_BYTES);
    }

    #[test]
    fn every_truncation_and_bad_value_is_malformed() {
        let bytes = chunk_bytes(&episode(2), false);
        for cut in 0..bytes.len() {
            let error = transitions(&bytes[..cut]).expect_err("a truncated chunk");
            assert_eq!(error.refusal(), Refusal::Malformed, "cut at {cut}: {error}");
        }
        let mut bad = episode(1);
        bad[0].reward = f32::INFINITY;
        let error = transitions(&chunk_bytes(&bad, true)).unwrap_err();
        assert!(error.to_string().contains("reward"), "{error}");
        let mut mixed = episode(2);
        mixed[1].actor_id = 8;
        assert!(transitions(&chunk_bytes(&mixed, false)).is_err());
        let garbage = vec![0xAB; 300];
        assert_eq!(
            ActorMessage::decode(&garbage, 5).unwrap_err().refusal(),
            Refusal::Malformed
        );
    }

    #[test]
    fn a_metrics_address_must_be_host_port() {
        let hello = |metrics: &str| {
            ActorMessage::Hello(Hello {
                actor_id: 1,
                token: 2,
                next_seq: 0,
                metrics: metrics.into(),
            })
            .encode(9)
        };
        for good in ["", "10.0.0.5:9100", "actor-3.unload.svc:9100", "[::1]:9100"] {
            assert!(ActorMessage::decode(&hello(good), 9).is_ok(), "{good}");
        }
        for bad in [
            "1.2.3.4:9\nmetrics on http://6.6.6.6:666/metrics",
            "host:port",
            "host",
            "a b:1",
            "[zz]:1",
            "h/x:80",
        ] {
            let error = ActorMessage::decode(&hello(bad), 9).unwrap_err();
            assert_eq!(error.refusal(), Refusal::Malformed, "{bad}");
            assert!(!error.to_string().contains('\n'), "{error}");
        }
    }

    #[test]
    fn every_message_round_trips_and_another_config_is_refused_as_such() {
        let messages = [
            ActorMessage::Hello(Hello {
                actor_id: 100,
                token: 42,
                next_seq: 17,
                metrics: "10.0.0.5:9100".into(),
            }),
            ActorMessage::WeightsRequest(WeightsRequest {
                have: 3,
                fp32: true,
            }),
            ActorMessage::Chunk(Chunk::pack(11, 40, &episode(3), true)),
        ];
        for message in messages {
            let bytes = message.encode(9);
            assert_eq!(ActorMessage::decode(&bytes, 9).unwrap(), message);
            assert_eq!(
                ActorMessage::decode(&bytes, 10).unwrap_err(),
                DecodeError::ConfigMismatch {
                    theirs: 9,
                    ours: 10
                }
            );
            let mut longer = bytes.clone();
            longer.push(0);
            assert!(ActorMessage::decode(&longer, 9).is_err(), "a trailing byte");
        }
    }
}
