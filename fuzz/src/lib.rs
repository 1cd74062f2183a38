//! The fuzz targets: each feeds one input to the decoders of bytes that another process
//! or an earlier run wrote, as the receiving code does, and says whether one accepted
//! it. A target must return for every input (an error is the expected answer to nearly
//! all of them); a panic, an abort or an allocation above [`MAX_ALLOCATION`] is a
//! finding.
//!
//! `fuzz/libfuzzer/` runs them under cargo-fuzz (libFuzzer); `tests/corpora.rs` replays
//! the committed corpora in `fuzz/corpus/<target>/`; [`seeds`] writes the seed corpora
//! from real messages and files.

#![warn(missing_docs)]

pub mod seeds;
mod targets;

pub use targets::{
    checkpoint_manifest, checkpoint_tensors, replay_snapshot, training_config, weights,
    zenoh_actor, zenoh_learner,
};

/// The largest allocation a decoder may make for any input (bytes): what the largest
/// valid message of a run's config needs (a chunk of 1,024 transitions, 25 MiB), with
/// room to spare. libFuzzer enforces it with `-malloc_limit_mb`.
pub const MAX_ALLOCATION: usize = 64 << 20;

/// A target: feeds one input to its decoders; true if one accepted it.
pub type Target = fn(&[u8]) -> bool;

/// Every target by name (the name of its corpus directory and of its libFuzzer binary).
pub const TARGETS: [(&str, Target); 7] = [
    ("zenoh_actor", zenoh_actor),
    ("zenoh_learner", zenoh_learner),
    ("weights", weights),
    ("replay_snapshot", replay_snapshot),
    ("checkpoint_manifest", checkpoint_manifest),
    ("checkpoint_tensors", checkpoint_tensors),
    ("training_config", training_config),
];
