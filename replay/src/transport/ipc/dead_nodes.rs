//! The cleanup of dead nodes, including the nodes iceoryx2 0.10 cannot clean up alone.
//!
//! A node's files are static storages, created read-write and made read-only once
//! written. iceoryx2's listings skip a storage still read-write (it may be being
//! written), so a process killed while it creates one (a service tag is made first
//! when a node opens a service) leaves a file that no cleanup sees. Its node
//! directory never empties, and every cleanup of that node fails. A node that is dead
//! finishes nothing, so such a file in its directory is removed here before the
//! cleanup.

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;

use super::Svc;

/// The mode of a static storage of iceoryx2 0.10 while it is being created.
const UNFINISHED_MODE: u32 = 0o600;

/// Removes the resources of every dead node that this process may remove, waiting up
/// to `wait` for a node another process is cleaning up.
pub(super) fn cleanup_dead_nodes(node: &Node<Svc>, wait: Duration) {
    let root = PathBuf::from(node.config().global.node_dir().to_string());
    let _ = Node::<Svc>::list(node.config(), |state| {
        if let NodeState::Dead(dead) = state {
            remove_unfinished_files(&root.join(dead.id().value().to_string()));
            let _ = dead.blocking_remove_stale_resources(wait);
        }
        CallbackProgression::Continue
    });
}

/// Removes the unfinished storages in the directory of a dead node.
fn remove_unfinished_files(directory: &Path) {
    for entry in std::fs::read_dir(directory).into_iter().flatten().flatten() {
        let unfinished = entry
            .metadata()
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o777 == UNFINISHED_MODE);
        if unfinished {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}
