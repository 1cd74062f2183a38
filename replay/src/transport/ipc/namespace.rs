//! Each service name's own corner of iceoryx2: a root directory and a /dev/shm prefix
//! derived from `service.name`, so every process of one replay finds the others and
//! what the replay's processes leave can be removed as a whole once none lives.
//! iceoryx2 0.10 leaves a few files of a process killed while it creates them
//! (a node, an event), which no cleanup of dead nodes finds.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context;
use iceoryx2::prelude::*;

use super::Svc;
use crate::config::ServiceConfig;
use crate::fnv1a;

/// Where iceoryx2 keeps the shared memory of every node and service.
const SHARED_MEMORY: &str = "/dev/shm";

/// The iceoryx2 files of one `service.name`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IpcNamespace {
    root: PathBuf,
    prefix: String,
}

impl IpcNamespace {
    /// How long a namespace without a live node must have been left alone before it
    /// counts as abandoned.
    pub const LEFT_ALONE: Duration = Duration::from_secs(60);

    /// The namespace of `config.name`, inside iceoryx2's configured root and prefix.
    pub fn of(config: &ServiceConfig) -> Self {
        // Short: an event's socket path (root, prefix, an id of up to 39 digits) must
        // stay within the 108 bytes of a Unix socket address.
        Self::tagged(&format!("u{:012x}", fnv1a(config.name.as_bytes()) >> 16))
    }

    /// Whether `name` is a tag [`Self::of`] makes: `u` and 12 hex digits.
    fn is_tag(name: &str) -> bool {
        name.len() == 13
            && name.starts_with('u')
            && name[1..].bytes().all(|b| b.is_ascii_hexdigit())
    }

    fn tagged(tag: &str) -> Self {
        let global = &Config::global_config().global;
        Self {
            root: iceoryx2_root().join(tag),
            prefix: format!("{}{tag}_", global.prefix),
        }
    }

    /// Every namespace without a live node whose nodes nothing changed for
    /// [`Self::LEFT_ALONE`]: what the killed processes of ended runs, tests and benches left.
    pub fn abandoned() -> Vec<Self> {
        let entries = std::fs::read_dir(iceoryx2_root())
            .into_iter()
            .flatten()
            .flatten();
        entries
            .filter_map(|entry| {
                let name = entry.file_name();
                let tag = name.to_string_lossy();
                Self::is_tag(&tag).then(|| Self::tagged(&tag))
            })
            .filter(Self::is_abandoned)
            .collect()
    }

    fn is_abandoned(&self) -> bool {
        let Ok(config) = self.iceoryx2_config() else {
            return false;
        };
        // A process starting here writes in its node directory first.
        let nodes = PathBuf::from(config.global.node_dir().to_string());
        let changed = std::fs::metadata(&nodes).or_else(|_| std::fs::metadata(&self.root));
        let quiet = changed
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|age| age >= Self::LEFT_ALONE));
        let mut live = false;
        let listed = Node::<Svc>::list(&config, |state| {
            live |= !matches!(state, NodeState::Dead(_));
            CallbackProgression::Continue
        });
        quiet && listed.is_ok() && !live
    }

    /// Whether `path` (in /dev/shm or under iceoryx2's root) is one of its files.
    pub fn holds(&self, path: &Path) -> bool {
        let in_shm = path.parent() == Some(Path::new(SHARED_MEMORY))
            && path
                .file_name()
                .is_some_and(|name| name.to_string_lossy().starts_with(&self.prefix));
        in_shm || path.starts_with(&self.root)
    }

    /// The namespace the file `path` (in /dev/shm or under iceoryx2's root) belongs to,
    /// if any: what a test that runs beside others checks its own leftovers by.
    pub fn owning(path: &Path) -> Option<Self> {
        let tag = if path.parent() == Some(Path::new(SHARED_MEMORY)) {
            let name = path.file_name()?.to_string_lossy().into_owned();
            let global = Config::global_config().global.prefix.to_string();
            name.strip_prefix(&global)?.get(..13)?.to_string()
        } else {
            let inside = path.strip_prefix(iceoryx2_root()).ok()?;
            inside
                .components()
                .next()?
                .as_os_str()
                .to_string_lossy()
                .into_owned()
        };
        let namespace = Self::is_tag(&tag).then(|| Self::tagged(&tag))?;
        namespace.holds(path).then_some(namespace)
    }

    /// The directory of its nodes and service descriptions.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The start of the name of each of its files, in /dev/shm and under its root.
    pub fn file_prefix(&self) -> &str {
        &self.prefix
    }

    /// The iceoryx2 config whose nodes live in this namespace.
    pub fn iceoryx2_config(&self) -> anyhow::Result<Config> {
        let mut config = Config::global_config().clone();
        let root = format!("{}/", self.root.display());
        let path = iceoryx2::prelude::Path::new(root.as_bytes())
            .map_err(|e| anyhow::anyhow!("bad iceoryx2 root {root:?}: {e:?}"))?;
        config.global.set_root_path(&path);
        config.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|e| anyhow::anyhow!("bad iceoryx2 prefix {:?}: {e:?}", self.prefix))?;
        // Dead nodes are cleaned up by `dead_nodes` alone, which first removes what
        // iceoryx2 cannot see: a process whose own try failed could not try again.
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        config.global.service.cleanup_dead_nodes_on_open = false;
        Ok(config)
    }

    /// Removes every file of the namespace; returns how many. Only for when no process
    /// of this service name lives: its shared memory goes with them. A file that cannot
    /// be removed does not stop the rest from being removed: the first error is returned
    /// after all were tried.
    pub fn remove(&self) -> anyhow::Result<usize> {
        let mut removed = count_files(&self.root);
        let mut first_error = match std::fs::remove_dir_all(&self.root) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                removed -= count_files(&self.root).min(removed);
                Some(
                    anyhow::Error::new(e).context(format!("cannot remove {}", self.root.display())),
                )
            }
            _ => None,
        };
        let entries = std::fs::read_dir(SHARED_MEMORY)
            .with_context(|| format!("cannot list {SHARED_MEMORY}"))?;
        for entry in entries.flatten() {
            if !entry
                .file_name()
                .to_string_lossy()
                .starts_with(&self.prefix)
            {
                continue;
            }
            match std::fs::remove_file(entry.path()) {
                Ok(()) => removed += 1,
                // Gone since the listing: what removing it was for.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => {
                    let error = anyhow::Error::new(e)
                        .context(format!("cannot remove {}", entry.path().display()));
                    first_error.get_or_insert(error);
                }
            }
        }
        match first_error {
            Some(error) => Err(error),
            None => Ok(removed),
        }
    }
}

/// iceoryx2's configured root directory.
fn iceoryx2_root() -> PathBuf {
    PathBuf::from(Config::global_config().global.root_path().to_string())
}

/// The files under `directory`, at any depth.
fn count_files(directory: &Path) -> usize {
    std::fs::read_dir(directory)
        .into_iter()
        .flatten()
        .flatten()
        .map(|entry| match entry.file_type() {
            Ok(kind) if kind.is_dir() => count_files(&entry.path()),
            _ => 1,
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_root_that_cannot_be_removed_leaves_no_shared_memory_file_behind() {
        let tag = format!("u{:012x}", u64::from(std::process::id()) | 0xfeed_0000_0000);
        let namespace = IpcNamespace::tagged(&tag);
        // A file where the root directory should be: removing it as a directory fails.
        std::fs::create_dir_all(namespace.root().parent().unwrap()).unwrap();
        std::fs::write(namespace.root(), b"not a directory").unwrap();
        let shm =
            Path::new(SHARED_MEMORY).join(format!("{}node.global_mgmt", namespace.file_prefix()));
        std::fs::write(&shm, b"x").unwrap();
        let error = namespace.remove().unwrap_err();
        assert!(format!("{error:#}").contains("cannot remove"), "{error:#}");
        assert!(!shm.exists(), "the shared-memory file was left behind");
        std::fs::remove_file(namespace.root()).unwrap();
    }
}
