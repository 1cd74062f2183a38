//! iceoryx2 transport between processes: zero-copy shared-memory payloads of
//! [`Transition`]s (actors -> service) and [`messages::BatchItem`]s (service -> learner),
//! one file per end:
//! - [`IpcSink`]: an actor's end; reconnects when the replay restarts;
//! - [`IpcLearner`]: the learner's end; re-sends its request after a replay restart;
//! - [`IpcServer`]: the replay service's end; refuses peers with another config;
//! - [`LatestTopic`]: a channel of the run's own beside the replay's services (the
//!   weights travel on one, in `unload-launcher`);
//! - [`IpcNamespace`]: the files of one `service.name`, removable as a whole;
//! - `services`: the services under the prefix `service.name`, all with explicit limits;
//! - `dead_nodes`: the cleanup of killed peers' nodes, those iceoryx2 misses included.
//!
//! Handling of iceoryx2 0.10's traps: every sender waits at most `send_retry_ms` on a
//! full receiver, then cleans up dead nodes and retries only if the receiver still
//! exists, so `kill -9` of any peer blocks nobody; a client only sends data after a
//! hello round trip (a subscriber can miss what was sent before its first receive);
//! send() updates connections, so late joiners are seen; nodes leave signals to us.
//!
//! Trust boundary: the shared memory belongs to the Unix user running the roles. A
//! peer is assumed to be this build; everything a receiver can check (config
//! fingerprint, lengths, checksums, values) is checked, the rest (the layout of a
//! `repr(C)` payload) is trusted.

mod dead_nodes;
mod latest;
mod learner;
pub mod messages;
mod namespace;
mod server;
mod services;
mod sink;

pub use latest::LatestTopic;
pub use learner::IpcLearner;
pub use namespace::IpcNamespace;
pub use server::IpcServer;
pub use sink::IpcSink;

use iceoryx2::prelude::*;

use crate::config::ReplayConfig;
use crate::fnv1a;
use crate::{MASK_WORDS, OBS_BYTES, Transition};

/// The iceoryx2 service type of every end (thread-safe ports).
pub type Svc = ipc_threadsafe::Service;

/// How peers use the services (2: every sender notifies the receiver's wake event),
/// part of the fingerprint: a peer of another build that would not wake the replay is
/// refused at the handshake.
const PROTOCOL: u32 = 2;

/// Fingerprint of everything in `config` that peers of one replay must agree on: the
/// protocol, the replay and rate-limiter parameters, the transport's sizes and the
/// transition layout. Names, paths and timings are left out.
pub fn config_fingerprint(config: &ReplayConfig) -> u64 {
    let s = &config.service;
    let text = format!(
        "protocol {PROTOCOL}|{:?}|{:?}|actors {} chunk {} queue {} batch {}|obs {OBS_BYTES} mask {MASK_WORDS} transition {}",
        config.replay,
        config.rate_limiter,
        s.max_actors,
        s.actor_chunk,
        s.actor_queue,
        s.max_batch,
        size_of::<Transition>(),
    );
    fnv1a(text.as_bytes())
}

/// Removes what killed processes left of `config`'s services in shared memory, so a
/// new run starts cleanly, and every other namespace abandoned by killed processes.
pub fn cleanup_stale(config: &ReplayConfig) -> anyhow::Result<()> {
    // Opening cleans up the dead nodes of the namespace.
    services::Services::open(&config.service)?;
    let ours = IpcNamespace::of(&config.service);
    for namespace in IpcNamespace::abandoned() {
        if namespace != ours {
            namespace.remove()?;
        }
    }
    Ok(())
}
