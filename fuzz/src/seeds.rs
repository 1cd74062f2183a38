//! The seed corpora: real messages encoded by the senders' own encoders and real files
//! written by the writers, one file per seed in `corpus/<target>/seed-<name>`.

use anyhow::Context;
use std::path::Path;
use unload_actors::sample_transitions;
use unload_launcher::training_config::TrainConfig;
use unload_learner::Learner;
use unload_remote::wire::{
    ActorMessage, Chunk, Hello, LearnerMessage, LearnerRequest, Refusal, SampleAsk, WeightsRequest,
    encode_batch,
};
use unload_replay::PrioritizedReplay;
use unload_replay::transport::ipc::config_fingerprint;

use crate::targets::{BATCH, snapshot_params, tiny_learner};

/// Writes every target's seeds under `corpus`.
pub fn write_all(corpus: &Path) -> anyhow::Result<()> {
    let transitions = sample_transitions::random_safe(1)?;
    let config = TrainConfig::preset("quick")?;
    let fingerprint = config_fingerprint(&config.replay);
    let token = 0x5eed;
    let learner = Learner::new(tiny_learner())?;
    let weights = learner.policy_weights()?;
    let mut replay = PrioritizedReplay::new(snapshot_params());
    replay.insert_all(&transitions[..6]);
    let batch = replay.sample(BATCH).context("a batch of the seed replay")?;

    let actor_messages = [
        (
            "hello",
            ActorMessage::Hello(Hello {
                actor_id: 1,
                token,
                next_seq: 0,
                metrics: "127.0.0.1:9102".into(),
            }),
        ),
        (
            "weights-request",
            ActorMessage::WeightsRequest(WeightsRequest {
                have: 3,
                fp32: false,
            }),
        ),
        (
            "chunk",
            ActorMessage::Chunk(Chunk::pack(token, 0, &transitions[..3], false)),
        ),
        (
            "chunk-lz4",
            ActorMessage::Chunk(Chunk::pack(token, 0, &transitions[..3], true)),
        ),
    ];
    for (name, message) in actor_messages {
        write(corpus, "zenoh_actor", name, &message.encode(fingerprint))?;
    }
    write(
        corpus,
        "zenoh_actor",
        "refusal",
        &Refusal::Malformed.reply("bad chunk"),
    )?;

    let priorities = vec![0.5; batch.keys.len()];
    let blob = weights.to_bytes_bf16();
    let learner_requests = [
        (
            "sample",
            LearnerMessage::Sample(SampleAsk {
                batch_size: BATCH as u32,
                wait_ms: 100,
            }),
        ),
        (
            "priorities",
            LearnerMessage::Priorities {
                keys: batch.keys[..].into(),
                priorities: priorities[..].into(),
            },
        ),
        ("publish", LearnerMessage::Publish(&blob)),
    ];
    for (name, message) in learner_requests {
        let request = LearnerRequest { token, message };
        write(corpus, "zenoh_learner", name, &request.encode(fingerprint))?;
    }
    for (name, lz4) in [("batch", false), ("batch-lz4", true)] {
        write(corpus, "zenoh_learner", name, &encode_batch(&batch, lz4))?;
    }

    write(corpus, "weights", "fp32", &weights.to_bytes())?;
    write(corpus, "weights", "bf16", &weights.to_bytes_bf16())?;

    let scratch = std::env::temp_dir().join(format!("unload-fuzz-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&scratch)?;
    let snapshot = scratch.join("replay.snapshot");
    replay.write_snapshot(&snapshot)?;
    write(
        corpus,
        "replay_snapshot",
        "snapshot",
        &std::fs::read(&snapshot)?,
    )?;
    let checkpoint = scratch.join("checkpoint");
    learner.save_checkpoint(&checkpoint, serde_json::json!({"env_steps": 0}))?;
    let manifest = std::fs::read(checkpoint.join("checkpoint.json"))?;
    write(corpus, "checkpoint_manifest", "manifest", &manifest)?;
    let tensors = std::fs::read(checkpoint.join("target.safetensors"))?;
    write(corpus, "checkpoint_tensors", "target", &tensors)?;
    std::fs::remove_dir_all(&scratch)?;

    let presets = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/train");
    for entry in std::fs::read_dir(&presets)? {
        let path = entry?.path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let name = path
            .file_stem()
            .context("a preset file name")?
            .to_string_lossy();
        write(corpus, "training_config", &name, &std::fs::read(&path)?)?;
    }
    Ok(())
}

fn write(corpus: &Path, target: &str, name: &str, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = corpus.join(target);
    std::fs::create_dir_all(&dir)?;
    let path = dir.join(format!("seed-{name}"));
    std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))
}
