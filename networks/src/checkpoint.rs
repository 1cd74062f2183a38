//! Checkpoints: online and target critics, Adam moments, counters and the config in one
//! directory, written atomically (a temporary sibling directory renamed into place).
//!
//! Layout: `online.safetensors`, `target.safetensors`, `adam_m.safetensors`,
//! `adam_v.safetensors` (fp32, NCHW, named as [`crate::Architecture::param_specs`]),
//! and `checkpoint.json` (format, counters, config, caller's extra data, file sizes and
//! checksums).
//!
//! Rotation: a save writes `.NAME.tmp` next to `NAME`, moves `NAME` to `.NAME.old`,
//! moves `.NAME.tmp` to `NAME`, then removes `.NAME.old`, syncing each step. A process
//! that dies in between leaves `.NAME.old` as the only checkpoint: loading `NAME` then
//! falls back to it (and says so on stderr), and the next save replaces it.
//!
//! Checksums: each tensor file's FNV-1a 64 is stored in the manifest and checked when
//! the file is loaded, so bytes corrupted in place are refused. Format 1 checkpoints
//! (before checksums) still load, with a warning that they cannot be checked.

use std::collections::BTreeMap;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};
use unload_types::Fnv1a;

use crate::config::{LearnerConfig, NetworkConfig};
use crate::networks::Architecture;
use crate::weights::PolicyWeights;

/// Layout written: format 1 plus `checksums`.
const FORMAT: u32 = 2;
/// The layout without checksums, still read.
const FORMAT_UNCHECKED: u32 = 1;
const MANIFEST: &str = "checkpoint.json";
/// The tensor files of a checkpoint, in the order of [`LearnerState::parts`].
pub const PARTS: [&str; 4] = ["online", "target", "adam_m", "adam_v"];

/// The manifest of a checkpoint directory.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Layout version of the directory.
    pub format: u32,
    /// Learner updates done.
    pub updates: u64,
    /// Adam steps done (bias correction).
    pub adam_step: u64,
    /// Parameter count of the network (a quick consistency check).
    pub param_count: usize,
    /// The learner configuration of the run.
    pub config: LearnerConfig,
    /// Whatever the caller stored with it (env steps, episodes, RNG seeds, ...).
    pub extra: serde_json::Value,
    /// Byte size of each tensor file: a shorter file means a partial checkpoint.
    pub files: BTreeMap<String, u64>,
    /// FNV-1a 64 of each tensor file's bytes, 16 hex digits (empty in format 1).
    #[serde(default)]
    pub checksums: BTreeMap<String, String>,
}

/// A learner's state as a checkpoint stores it.
pub struct LearnerState<'a> {
    /// The learner configuration of the run.
    pub config: &'a LearnerConfig,
    /// Learner updates done.
    pub updates: u64,
    /// Adam steps done.
    pub adam_step: u64,
    /// The online and target critics and the two Adam moments, in [`PARTS`] order.
    pub parts: [&'a [Tensor]; 4],
}

/// What a checkpoint holds besides its manifest: fp32 CPU tensors in [`PARTS`] order.
pub type Parts = [Vec<Tensor>; 4];

/// Writes a checkpoint of `state` plus `extra` to `dir`, replacing an existing one only
/// once the new one is complete and synced, calling `before(step)` ahead of each change
/// to the rotation (an error from it stops the save there, as a crash would). At every
/// moment `dir` or its fallback `.NAME.old` holds a good checkpoint (see the module
/// docs).
pub fn save(
    dir: &Path,
    state: &LearnerState<'_>,
    extra: serde_json::Value,
    before: &mut dyn FnMut(&str) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let tmp = sibling(dir, "tmp")?;
    if tmp.exists() {
        fs::remove_dir_all(&tmp).with_context(|| format!("removing stale {}", tmp.display()))?;
    }
    fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let arch = Architecture::new(state.config.network);
    let names: Vec<String> = arch.param_specs().into_iter().map(|s| s.name).collect();
    let mut files = BTreeMap::new();
    let mut checksums = BTreeMap::new();
    for (part, tensors) in PARTS.iter().zip(state.parts) {
        let file = format!("{part}.safetensors");
        let path = tmp.join(&file);
        let host = tensors
            .iter()
            .map(|t| {
                Ok(t.f_detach()?
                    .f_to_device(tch::Device::Cpu)?
                    .f_to_kind(Kind::Float)?
                    .f_contiguous()?)
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let named: Vec<(&str, &Tensor)> = names.iter().map(String::as_str).zip(&host).collect();
        Tensor::write_safetensors(&named, &path)
            .with_context(|| format!("writing {}", path.display()))?;
        files.insert(file.clone(), sync(&path)?);
        checksums.insert(file, checksum(&path)?);
    }
    let meta = CheckpointMeta {
        format: FORMAT,
        updates: state.updates,
        adam_step: state.adam_step,
        param_count: arch.param_count(),
        config: state.config.clone(),
        extra,
        files,
        checksums,
    };
    let manifest = tmp.join(MANIFEST);
    fs::write(&manifest, serde_json::to_vec_pretty(&meta)?)
        .with_context(|| format!("writing {}", manifest.display()))?;
    sync(&manifest)?;
    sync_dir(&tmp)?;
    rotate(&tmp, dir, before)
}

/// Reads the checkpoint at `dir` (or its fallback, see [`checkpoint_exists`]), every
/// file checked against its checksum, for a learner whose network is `network`.
pub fn load(dir: &Path, network: NetworkConfig) -> anyhow::Result<(CheckpointMeta, Parts)> {
    let (found, meta) = open(dir)?;
    ensure!(
        meta.config.network == network,
        "checkpoint {} holds a network with {}, but the config asks for {network}: resume \
         with the run's own config",
        found.display(),
        meta.config.network,
    );
    let arch = Architecture::new(network);
    let [online, target, m, v] = PARTS.map(|part| read_part(&found, &meta, part, &arch));
    Ok((meta, [online?, target?, m?, v?]))
}

/// Whether a checkpoint is stored at `dir`, or at its fallback `.NAME.old` (left when
/// a save was interrupted between its two renames). Launchers should resume when this
/// is true rather than start fresh: a fresh run's first save would replace it. True
/// does not promise an intact checkpoint; [`load`] checks that and says
/// what is wrong.
pub fn checkpoint_exists(dir: &Path) -> bool {
    dir.is_dir() || sibling(dir, "old").is_ok_and(|old| old.is_dir())
}

/// Reads and checks the manifest of the checkpoint at `dir`, or at its fallback
/// (complete, known format, files present with the recorded sizes). The files'
/// checksums are checked when they are loaded ([`load`],
/// [`load_policy_weights`]).
pub fn read_meta(dir: &Path) -> anyhow::Result<CheckpointMeta> {
    Ok(open(dir)?.1)
}

/// The target critics of the checkpoint in `dir` (or its fallback) as policy weights
/// (for evaluation), with the config they were trained with.
pub fn load_policy_weights(dir: &Path) -> anyhow::Result<(PolicyWeights, LearnerConfig)> {
    let (found, meta) = open(dir)?;
    let arch = Architecture::new(meta.config.network);
    let target = read_part(&found, &meta, "target", &arch)?;
    let weights = PolicyWeights::from_tensors(meta.updates, meta.config.network, &target)?;
    weights
        .validate()
        .with_context(|| format!("checkpoint {}", found.display()))?;
    Ok((weights, meta.config))
}

/// Moves the complete checkpoint `tmp` to `dir` so that a crash at any step leaves a
/// good checkpoint at `dir` or its fallback; `before` runs ahead of each step.
fn rotate(
    tmp: &Path,
    dir: &Path,
    before: &mut dyn FnMut(&str) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let old = sibling(dir, "old")?;
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if dir.exists() && old.exists() {
        // An earlier save stopped before removing the fallback: keep an intact one.
        if verify(dir).is_ok() {
            before("remove the stale fallback")?;
            remove(&old)?;
        } else {
            before("remove the broken checkpoint")?;
            remove(dir)?;
        }
        sync_dir(parent)?;
    }
    if dir.exists() {
        before("move the checkpoint to the fallback")?;
        fs::rename(dir, &old)
            .with_context(|| format!("moving the previous checkpoint {} aside", dir.display()))?;
        sync_dir(parent)?;
    }
    before("move the new checkpoint into place")?;
    fs::rename(tmp, dir)
        .with_context(|| format!("moving the new checkpoint into {}", dir.display()))?;
    sync_dir(parent)?;
    if old.exists() {
        before("remove the fallback")?;
        remove(&old)?;
        sync_dir(parent)?;
    }
    Ok(())
}

/// `dir` when it is a directory, else its fallback when that is (with a note on
/// stderr), else an error.
fn locate(dir: &Path) -> anyhow::Result<PathBuf> {
    if dir.is_dir() {
        return Ok(dir.to_path_buf());
    }
    let old = sibling(dir, "old")?;
    if old.is_dir() {
        eprintln!(
            "no checkpoint at {}: using {}, the previous checkpoint left by an interrupted \
             save (the next save replaces it)",
            dir.display(),
            old.display()
        );
        return Ok(old);
    }
    bail!(
        "no checkpoint directory at {} (nor its fallback {})",
        dir.display(),
        old.display()
    )
}

/// The checkpoint directory found for `dir` and its checked manifest.
fn open(dir: &Path) -> anyhow::Result<(PathBuf, CheckpointMeta)> {
    let found = locate(dir)?;
    let meta = check_manifest(&found)?;
    Ok((found, meta))
}

/// Reads the manifest of the directory `dir` and checks its format, config, file
/// sizes and (from format 2) that every file has a checksum.
fn check_manifest(dir: &Path) -> anyhow::Result<CheckpointMeta> {
    let manifest = dir.join(MANIFEST);
    let text = fs::read_to_string(&manifest).with_context(|| {
        format!(
            "{} is not a complete checkpoint: cannot read {MANIFEST}",
            dir.display()
        )
    })?;
    let meta: CheckpointMeta = serde_json::from_str(&text)
        .with_context(|| format!("{} is corrupt", manifest.display()))?;
    match meta.format {
        FORMAT => {}
        FORMAT_UNCHECKED => eprintln!(
            "warning: checkpoint {} has format {FORMAT_UNCHECKED}, without checksums: its \
             files load unchecked (the next save writes format {FORMAT})",
            dir.display()
        ),
        other => bail!(
            "checkpoint {} has format {other}, this build reads formats {FORMAT_UNCHECKED} \
             and {FORMAT}",
            dir.display()
        ),
    }
    meta.config
        .validate()
        .with_context(|| format!("checkpoint {} holds an invalid config", dir.display()))?;
    for part in PARTS {
        let file = format!("{part}.safetensors");
        let Some(&expected) = meta.files.get(&file) else {
            bail!("checkpoint {} lists no {file}", dir.display())
        };
        ensure!(
            meta.format == FORMAT_UNCHECKED || meta.checksums.contains_key(&file),
            "checkpoint {} is corrupt: its {MANIFEST} has no checksum for {file}",
            dir.display()
        );
        let path = dir.join(&file);
        let found = fs::metadata(&path)
            .with_context(|| format!("checkpoint {} is partial: {file} is missing", dir.display()))?
            .len();
        ensure!(
            found == expected,
            "checkpoint {} is partial or corrupt: {file} has {found} bytes, the manifest says {expected}",
            dir.display()
        );
    }
    Ok(meta)
}

/// Whether the directory `dir` is a complete checkpoint whose files match their
/// checksums.
fn verify(dir: &Path) -> anyhow::Result<()> {
    let meta = check_manifest(dir)?;
    PARTS
        .iter()
        .try_for_each(|part| verify_file(dir, &meta, part))
}

/// Checks one tensor file against the manifest's checksum (format 1: nothing to check).
fn verify_file(dir: &Path, meta: &CheckpointMeta, part: &str) -> anyhow::Result<()> {
    let file = format!("{part}.safetensors");
    let Some(expected) = meta.checksums.get(&file) else {
        return Ok(());
    };
    let path = dir.join(&file);
    let found = checksum(&path)?;
    if found == *expected {
        return Ok(());
    }
    let fallback = sibling(dir, "old")
        .ok()
        .filter(|old| old.is_dir())
        .map(|old| {
            format!(
                " ({} holds the previous checkpoint: move {} away to resume from it)",
                old.display(),
                dir.display()
            )
        })
        .unwrap_or_default();
    bail!(
        "checkpoint file {} is corrupt: its checksum is {found}, the manifest recorded \
         {expected}; resume from an older checkpoint or start fresh{fallback}",
        path.display()
    )
}

/// One tensor file, checked against its checksum and the architecture (names, shapes,
/// finite values).
fn read_part(
    dir: &Path,
    meta: &CheckpointMeta,
    part: &str,
    arch: &Architecture,
) -> anyhow::Result<Vec<Tensor>> {
    verify_file(dir, meta, part)?;
    let path = dir.join(format!("{part}.safetensors"));
    let mut by_name: BTreeMap<String, Tensor> = Tensor::read_safetensors(&path)
        .with_context(|| {
            format!(
                "checkpoint file {} is unreadable (corrupt?)",
                path.display()
            )
        })?
        .into_iter()
        .collect();
    arch.param_specs()
        .into_iter()
        .map(|spec| {
            let Some(t) = by_name.remove(&spec.name) else {
                bail!(
                    "{} lacks tensor {}: not a checkpoint of this network",
                    path.display(),
                    spec.name
                )
            };
            ensure!(
                t.size() == spec.shape && t.kind() == Kind::Float,
                "{}: tensor {} is {:?} {:?}, expected Float {:?}",
                path.display(),
                spec.name,
                t.kind(),
                t.size(),
                spec.shape
            );
            let finite = t.f_isfinite()?.f_all()?.f_int64_value(&[])? == 1;
            ensure!(
                finite,
                "{}: tensor {} holds NaN/inf",
                path.display(),
                spec.name
            );
            Ok(t)
        })
        .collect()
}

/// `dir` with its name prefixed by a dot and suffixed by `.tag` (same parent).
fn sibling(dir: &Path, tag: &str) -> anyhow::Result<PathBuf> {
    let name = dir
        .file_name()
        .with_context(|| format!("checkpoint path {} has no directory name", dir.display()))?;
    Ok(dir.with_file_name(format!(".{}.{tag}", name.to_string_lossy())))
}

fn remove(dir: &Path) -> anyhow::Result<()> {
    fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))
}

/// Flushes `path` to disk and returns its size.
fn sync(path: &Path) -> anyhow::Result<u64> {
    let file = fs::File::open(path).with_context(|| format!("reopening {}", path.display()))?;
    file.sync_all()
        .with_context(|| format!("syncing {}", path.display()))?;
    Ok(file.metadata()?.len())
}

/// Flushes the entries of directory `dir` (renames, new and removed files) to disk.
fn sync_dir(dir: &Path) -> anyhow::Result<()> {
    fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("syncing directory {}", dir.display()))
}

/// FNV-1a 64 of a file's bytes, as 16 hex digits.
fn checksum(path: &Path) -> anyhow::Result<String> {
    let mut file = fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut buf = vec![0u8; 1 << 20];
    let mut hash = Fnv1a::default();
    loop {
        let n = file
            .read(&mut buf)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            break;
        }
        hash.update(&buf[..n]);
    }
    Ok(format!("{:016x}", hash.finish()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Saves a small fresh network's state, its counter saying `updates`, to `dir`.
    fn save_small(
        dir: &Path,
        updates: u64,
        before: &mut dyn FnMut(&str) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let config: LearnerConfig =
            toml::from_str(include_str!("../tests/small_learner.toml")).unwrap();
        let params = Architecture::new(config.network).init_params(updates);
        let zeros: Vec<Tensor> = params.iter().map(Tensor::zeros_like).collect();
        let state = LearnerState {
            config: &config,
            updates,
            adam_step: updates,
            parts: [&params, &params, &zeros, &zeros],
        };
        save(dir, &state, serde_json::Value::Null, before)
    }

    fn copy_dir(from: &Path, to: &Path) {
        fs::create_dir_all(to).unwrap();
        for entry in fs::read_dir(from).unwrap() {
            let entry = entry.unwrap();
            fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }

    /// Flips one byte in the middle of `file` (same size).
    fn flip_byte(file: &Path) {
        let mut bytes = fs::read(file).unwrap();
        let at = bytes.len() / 2;
        bytes[at] ^= 0x01;
        fs::write(file, bytes).unwrap();
    }

    #[test]
    fn fnv1a_matches_the_reference_values() {
        let dir = std::env::temp_dir().join(format!("unload-fnv-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        for (text, hash) in [("", "cbf29ce484222325"), ("a", "af63dc4c8601ec8c")] {
            let path = dir.join("f");
            fs::write(&path, text).unwrap();
            assert_eq!(checksum(&path).unwrap(), hash, "{text:?}");
        }
        fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_crash_at_any_step_of_a_save_leaves_a_good_checkpoint() {
        let root = std::env::temp_dir().join(format!("unload-rotate-{}", std::process::id()));
        // Start states: a checkpoint; only its fallback (a crash between the renames);
        // both (a crash before removing the fallback); a corrupt one over a good fallback.
        for start in [
            "checkpoint",
            "fallback only",
            "both",
            "corrupt over fallback",
        ] {
            for crash_at in 0.. {
                let _ = fs::remove_dir_all(&root);
                let (dir, old) = (root.join("ckpt"), root.join(".ckpt.old"));
                save_small(&dir, 1, &mut |_| Ok(())).unwrap();
                match start {
                    "fallback only" => fs::rename(&dir, &old).unwrap(),
                    "both" => copy_dir(&dir, &old),
                    "corrupt over fallback" => {
                        copy_dir(&dir, &old);
                        flip_byte(&dir.join("online.safetensors"));
                    }
                    _ => {}
                }
                let (mut steps, mut crashed) = (0, false);
                let result = save_small(&dir, 2, &mut |step| {
                    crashed = steps == crash_at;
                    ensure!(!crashed, "crash before: {step}");
                    steps += 1;
                    Ok(())
                });
                let good: Vec<u64> = [&dir, &old]
                    .into_iter()
                    .filter(|d| verify(d).is_ok())
                    .map(|d| check_manifest(d).unwrap().updates)
                    .collect();
                let context = format!("start {start:?}, crash at step {crash_at}: {result:?}");
                assert!(result.is_ok() || crashed, "the save failed; {context}");
                assert!(!good.is_empty(), "no good checkpoint left; {context}");
                if start != "corrupt over fallback" {
                    // What a resume would load is intact.
                    let (found, meta) = open(&dir).unwrap();
                    verify(&found).unwrap();
                    assert!([1, 2].contains(&meta.updates), "{context}");
                }
                if result.is_ok() {
                    assert_eq!(good, [2], "{context}");
                    assert!(!old.exists() && !sibling(&dir, "tmp").unwrap().exists());
                    break;
                }
            }
        }
        fs::remove_dir_all(root).unwrap();
    }
}
