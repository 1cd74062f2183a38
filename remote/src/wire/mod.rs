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

pub use actor_messages::{
    ActorMessage, Chunk, ChunkHeader, Hello, MAX_CHUNK, WeightsRequest, actor_key, key_actor_id,
};
pub use envelope::WIRE_VERSION;
pub use learner_messages::{
    LearnerLimits, LearnerMessage, LearnerRequest, MAX_WAIT_MS, SampleAsk, batch_answer_bytes,
    decode_batch, encode_batch, published_weights,
};
pub use refusal::{DecodeError, Refusal};

use unload_launcher::training_config::TrainConfig;

/// The config fingerprint of every message of a run: the replay's (its transport
/// layout, [`unload_replay::transport::ipc::config_fingerprint`]) and the whole config
/// a remote role acts and learns with (scene, reward, exploration, network), so a role
/// with any other config is refused.
pub fn run_fingerprint(config: &TrainConfig) -> u64 {
    let text = config.to_toml().unwrap_or_default();
    let replay = unload_replay::transport::ipc::config_fingerprint(&config.replay);
    unload_types::fnv1a(format!("{replay:016x}|{text}").as_bytes())
}
