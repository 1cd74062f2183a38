//! The targets themselves.

use std::path::PathBuf;
use std::sync::OnceLock;
use unload_launcher::training_config::TrainConfig;
use unload_networks::{
    Architecture, LearnerConfig, NetworkConfig, PolicyWeights, load_policy_weights, read_meta,
};
use unload_remote::wire::{
    ActorMessage, LearnerLimits, LearnerMessage, LearnerRequest, Refusal, decode_batch,
    published_weights,
};
use unload_replay::{Batch, PrioritizedReplay, ReplayConfig};

/// The replay's `service.max_batch` and `replay.capacity` the Zenoh decoders check against.
pub(crate) const MAX_BATCH: usize = 64;
pub(crate) const CAPACITY: usize = 1000;
/// The batch size a remote learner asks for.
pub(crate) const BATCH: usize = 4;

/// The config fingerprint in a message's header (0 if it is too short), so that the
/// fuzzer's inputs get past the check of it to their bodies.
fn fingerprint(data: &[u8]) -> u64 {
    data.get(8..16)
        .map_or(0, |b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
}

/// A message to the bridge from a remote actor (a hello, a weights request or a chunk
/// of transitions, with its transitions), or the bridge's refusal back.
pub fn zenoh_actor(data: &[u8]) -> bool {
    let message = match ActorMessage::decode(data, fingerprint(data)) {
        Ok(ActorMessage::Chunk(chunk)) => chunk.transitions().is_ok(),
        Ok(_) => true,
        Err(_) => false,
    };
    message || Refusal::parse(data).0.is_some()
}

/// A remote learner's request to the head (sample, priorities, publish with its
/// weights), and the head's batch answer to the remote learner.
pub fn zenoh_learner(data: &[u8]) -> bool {
    let limits = LearnerLimits {
        fingerprint: fingerprint(data),
        max_batch: MAX_BATCH,
        capacity: CAPACITY,
    };
    let request = match LearnerRequest::decode(data, &limits) {
        Ok(LearnerRequest {
            message: LearnerMessage::Publish(blob),
            ..
        }) => {
            static NETWORK: OnceLock<NetworkConfig> = OnceLock::new();
            let network = NETWORK.get_or_init(|| tiny_learner().network);
            published_weights(blob, network).is_ok()
        }
        Ok(_) => true,
        Err(_) => false,
    };
    request | decode_batch(data, BATCH, &mut Batch::default()).is_ok()
}

/// The weights payload an actor reads from iceoryx2 or from the head.
pub fn weights(data: &[u8]) -> bool {
    PolicyWeights::from_bytes(data)
        .and_then(|w| w.validate())
        .is_ok()
}

/// A replay snapshot file (read with the quick preset's replay settings at capacity
/// [`CAPACITY`]).
pub fn replay_snapshot(data: &[u8]) -> bool {
    let path = scratch().join("replay.snapshot");
    std::fs::write(&path, data).expect("scratch file");
    PrioritizedReplay::read_snapshot(&path, &snapshot_params()).is_ok()
}

/// A checkpoint's manifest (`checkpoint.json`), its part files absent.
pub fn checkpoint_manifest(data: &[u8]) -> bool {
    let dir = scratch().join("manifest");
    reset_dir(&dir);
    std::fs::write(dir.join("checkpoint.json"), data).expect("scratch file");
    // The part files are absent: a manifest that parses fails on them, after its checks.
    let error = read_meta(&dir).expect_err("no part files");
    format!("{error:#}").contains("safetensors")
}

/// A checkpoint's tensors file, listed by a valid manifest of [`tiny_learner`]'s network
/// (format 1: no checksums, so the bytes reach the tensor reader).
pub fn checkpoint_tensors(data: &[u8]) -> bool {
    let dir = scratch().join("tensors");
    reset_dir(&dir);
    let parts = ["online", "target", "adam_m", "adam_v"];
    let files: serde_json::Map<String, serde_json::Value> = parts
        .iter()
        .map(|p| (format!("{p}.safetensors"), data.len().into()))
        .collect();
    let config = tiny_learner();
    let manifest = serde_json::json!({
        "format": 1,
        "param_count": Architecture::new(config.network).param_count(),
        "config": config,
        "updates": 0,
        "adam_step": 0,
        "files": files,
        "extra": {},
    });
    std::fs::write(dir.join("checkpoint.json"), manifest.to_string()).expect("scratch file");
    for part in parts {
        std::fs::write(dir.join(format!("{part}.safetensors")), data).expect("scratch file");
    }
    load_policy_weights(&dir).is_ok()
}

/// A training config file (and the replay's config file read on its own).
pub fn training_config(data: &[u8]) -> bool {
    let Ok(text) = std::str::from_utf8(data) else {
        return false;
    };
    let train = TrainConfig::from_toml(text).is_ok();
    let replay = ReplayConfig::from_toml_str(text).is_ok();
    train || replay
}

/// The quick preset's learner with the smallest network (1 critic, width / 16): small
/// seeds, so that the fuzzer's mutations reach every part of a file.
pub(crate) fn tiny_learner() -> LearnerConfig {
    let mut config = TrainConfig::preset("quick")
        .expect("the built-in quick preset")
        .learner;
    config.network.critics = 1;
    config.network.width_divisor = 16;
    config
}

/// The replay parameters snapshots are read (and the seeds written) with.
pub(crate) fn snapshot_params() -> unload_replay::ReplayParams {
    let mut params = TrainConfig::preset("quick")
        .expect("the embedded quick preset")
        .replay
        .replay;
    params.capacity = CAPACITY;
    params
}

/// A directory of this process and thread for the files a target writes.
fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "unload-fuzz-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}

fn reset_dir(dir: &std::path::Path) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).expect("scratch directory");
}
