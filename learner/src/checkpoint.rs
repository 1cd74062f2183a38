//! Checkpoints: online and target critics, Adam moments, counters and the config in one
//! directory, written atomically (a temporary sibling directory renamed into place).
//!
//! Layout: `online.safetensors`, `target.safetensors`, `adam_m.safetensors`,
//! `adam_v.safetensors` (fp32, NCHW, named as [`crate::Architecture::param_specs`]),
//! and `checkpoint.json` (format, counters, config, caller's extra data, file sizes).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

use crate::config::LearnerConfig;
use crate::learning::Learner;
use crate::networks::Architecture;
use crate::weights::PolicyWeights;

const FORMAT: u32 = 1;
const MANIFEST: &str = "checkpoint.json";
const PARTS: [&str; 4] = ["online", "target", "adam_m", "adam_v"];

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
}

impl Learner {
    /// Writes a checkpoint of the whole learner state plus `extra` to `dir`, replacing
    /// an existing one only once the new one is complete.
    pub fn save_checkpoint(&self, dir: &Path, extra: serde_json::Value) -> anyhow::Result<()> {
        let tmp = sibling(dir, "tmp")?;
        if tmp.exists() {
            fs::remove_dir_all(&tmp)
                .with_context(|| format!("removing stale {}", tmp.display()))?;
        }
        fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let names: Vec<String> = self
            .arch
            .param_specs()
            .into_iter()
            .map(|s| s.name)
            .collect();
        let mut files = BTreeMap::new();
        for (part, tensors) in
            PARTS
                .iter()
                .zip([&self.online, &self.target, &self.adam.m, &self.adam.v])
        {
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
            files.insert(file, sync(&path)?);
        }
        let meta = CheckpointMeta {
            format: FORMAT,
            updates: self.updates,
            adam_step: self.adam.step,
            param_count: self.arch.param_count(),
            config: self.config.clone(),
            extra,
            files,
        };
        let manifest = tmp.join(MANIFEST);
        fs::write(&manifest, serde_json::to_vec_pretty(&meta)?)
            .with_context(|| format!("writing {}", manifest.display()))?;
        sync(&manifest)?;
        let old = sibling(dir, "old")?;
        if dir.exists() {
            if old.exists() {
                fs::remove_dir_all(&old)
                    .with_context(|| format!("removing stale {}", old.display()))?;
            }
            fs::rename(dir, &old).with_context(|| {
                format!("moving the previous checkpoint {} aside", dir.display())
            })?;
        }
        fs::rename(&tmp, dir)
            .with_context(|| format!("moving the new checkpoint into {}", dir.display()))?;
        if old.exists() {
            fs::remove_dir_all(&old)
                .with_context(|| format!("removing the previous checkpoint {}", old.display()))?;
        }
        Ok(())
    }

    /// Restores a learner from `dir`: weights, target, Adam state and counters exactly
    /// as saved. `config` must describe the same network (K, width divisor); its other
    /// values (device, precision, hyperparameters) apply from here on.
    pub fn resume(dir: &Path, config: LearnerConfig) -> anyhow::Result<(Self, CheckpointMeta)> {
        let meta = read_meta(dir)?;
        ensure!(
            meta.config.network == config.network,
            "checkpoint {} holds a network with K = {}, width divisor {}, but the config asks for \
             K = {}, width divisor {}: resume with the run's own config",
            dir.display(),
            meta.config.network.critics,
            meta.config.network.width_divisor,
            config.network.critics,
            config.network.width_divisor
        );
        let arch = Architecture::new(config.network);
        let [online, target, m, v] = PARTS.map(|part| read_part(dir, part, &arch));
        let learner = Learner::from_parts(
            config,
            &online?,
            &target?,
            Some((meta.adam_step, m?, v?)),
            meta.updates,
        )?;
        Ok((learner, meta))
    }
}

/// Reads and checks the manifest of `dir` (complete, known format, files present with
/// the recorded sizes).
pub fn read_meta(dir: &Path) -> anyhow::Result<CheckpointMeta> {
    if !dir.is_dir() {
        let old = sibling(dir, "old")?;
        if old.is_dir() {
            bail!(
                "no checkpoint at {}, but {} exists: a save was interrupted; rename it to {} to use it",
                dir.display(),
                old.display(),
                dir.display()
            );
        }
        bail!("no checkpoint directory at {}", dir.display());
    }
    let manifest = dir.join(MANIFEST);
    let text = fs::read_to_string(&manifest).with_context(|| {
        format!(
            "{} is not a complete checkpoint: cannot read {MANIFEST}",
            dir.display()
        )
    })?;
    let meta: CheckpointMeta = serde_json::from_str(&text)
        .with_context(|| format!("{} is corrupt", manifest.display()))?;
    ensure!(
        meta.format == FORMAT,
        "checkpoint {} has format {}, this build reads {FORMAT}",
        dir.display(),
        meta.format
    );
    meta.config
        .validate()
        .with_context(|| format!("checkpoint {} holds an invalid config", dir.display()))?;
    for part in PARTS {
        let file = format!("{part}.safetensors");
        let Some(&expected) = meta.files.get(&file) else {
            bail!("checkpoint {} lists no {file}", dir.display())
        };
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

/// The target critics of the checkpoint in `dir` as policy weights (for evaluation),
/// with the config they were trained with.
pub fn load_policy_weights(dir: &Path) -> anyhow::Result<(PolicyWeights, LearnerConfig)> {
    let meta = read_meta(dir)?;
    let arch = Architecture::new(meta.config.network);
    let target = read_part(dir, "target", &arch)?;
    let weights = PolicyWeights::from_tensors(meta.updates, meta.config.network, &target)?;
    weights
        .validate()
        .with_context(|| format!("checkpoint {}", dir.display()))?;
    Ok((weights, meta.config))
}

/// One tensor file, checked against the architecture (names, shapes, finite values).
fn read_part(dir: &Path, part: &str, arch: &Architecture) -> anyhow::Result<Vec<Tensor>> {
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

/// Flushes `path` to disk and returns its size.
fn sync(path: &Path) -> anyhow::Result<u64> {
    let file = fs::File::open(path).with_context(|| format!("reopening {}", path.display()))?;
    file.sync_all()
        .with_context(|| format!("syncing {}", path.display()))?;
    Ok(file.metadata()?.len())
}
