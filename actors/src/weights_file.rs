//! Target-network weights between processes: the learner replaces one file
//! atomically (temp file + rename); actors notice the change by its modification time
//! and size, and read the new version.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

use anyhow::Context;
use unload_learner::PolicyWeights;

use crate::weights_source::WeightsSource;

/// A weights file: the learner publishes to it, actors read from it.
pub struct WeightsFile {
    path: PathBuf,
    /// (modified, length) of the file when last read, so an unchanged file costs a stat.
    seen: Mutex<Option<(SystemTime, u64)>>,
}

impl WeightsFile {
    /// The file at `path` (it need not exist yet).
    pub fn new(path: &Path) -> Self {
        Self {
            path: path.to_path_buf(),
            seen: Mutex::new(None),
        }
    }

    /// Replaces the file with `weights`; readers never see a partial file.
    pub fn publish(&self, weights: &PolicyWeights) -> anyhow::Result<()> {
        let tmp = self.path.with_extension("tmp");
        std::fs::write(&tmp, weights.to_bytes())
            .and_then(|()| std::fs::rename(&tmp, &self.path))
            .with_context(|| {
                format!(
                    "cannot publish weights to {} (disk full?)",
                    self.path.display()
                )
            })
    }
}

impl WeightsSource for WeightsFile {
    fn newer_than(&self, have: u64) -> anyhow::Result<Option<Arc<PolicyWeights>>> {
        let Ok(meta) = std::fs::metadata(&self.path) else {
            return Ok(None);
        };
        let stamp = (meta.modified()?, meta.len());
        let mut seen = self.seen.lock().unwrap_or_else(|e| e.into_inner());
        if *seen == Some(stamp) {
            return Ok(None);
        }
        let bytes = std::fs::read(&self.path)
            .with_context(|| format!("cannot read weights {}", self.path.display()))?;
        let weights = PolicyWeights::from_bytes(&bytes)
            .with_context(|| format!("corrupt weights file {}", self.path.display()))?;
        *seen = Some(stamp);
        Ok((weights.version != have).then(|| Arc::new(weights)))
    }
}
