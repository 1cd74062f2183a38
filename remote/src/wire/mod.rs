//! What travels over Zenoh between the head's bridge and a remote role: one message
//! enum per protocol, each decoded by its receiver into a typed value or a
//! [`DecodeError`] that says which [`Refusal`] the sender gets. Nothing a peer sends
//! can panic the receiver.
//!
//! - [`ActorMessage`]: a remote actor's hello, chunk of transitions or weights request;
//! - [`LearnerRequest`]: a remote learner's sample, priorities or publish request, and
//!   [`encode_batch`] and [`decode_batch`], the head's batch back.
//!
//! Every message starts with the same 16-byte header (magic, wire version, its kind,
//! the sender's config fingerprint), all integers little-endian, read with the one
//! `LeReader` of every protocol.

mod actor_messages;
mod envelope;
mod learner_messages;
mod refusal;

pub use actor_messages::{ActorMessage, Chunk, ChunkHeader, Hello, MAX_CHUNK, WeightsRequest};
pub use envelope::WIRE_VERSION;
pub use learner_messages::{
    LearnerLimits, LearnerMessage, LearnerRequest, MAX_WAIT_MS, SampleAsk, decode_batch,
    encode_batch, published_weights,
};
pub use refusal::{DecodeError, Refusal};
