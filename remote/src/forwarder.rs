//! One remote actor's forwarder on the head: a thread with its own iceoryx2
//! [`IpcSink`] that hands the actor's chunks to the replay in order, waiting (like a
//! local actor) while the rate limiter holds inserts back, and answers each query
//! only once the replay has the data.

use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use unload_replay::Shutdown;
use unload_replay::transport::ipc::IpcSink;
use unload_replay::{ReplayConfig, TransitionSink};
use zenoh::Wait;
use zenoh::query::Query;

use super::bridge_metrics::{REFUSED, TRANSITIONS, WIRE_BYTES};
use super::peers::{Admitted, Peers, Work};
use super::wire::{ActorMessage, DecodeError, Hello, Refusal};
use unload_types::Shown;

/// Answers `query` with `bytes`.
pub fn reply_ok(query: &Query, bytes: Vec<u8>) {
    if let Err(e) = query.reply(query.key_expr().clone(), bytes).wait() {
        eprintln!(
            "bridge: cannot answer {}: {e}",
            Shown(query.key_expr().as_str())
        );
    }
}

/// Refuses `query`: logs `why`, counts it, answers with the refusal.
pub fn refuse(query: &Query, refusal: Refusal, why: &str) {
    let key = Shown(query.key_expr().as_str());
    eprintln!("bridge: refused a message on {key}: {why}");
    REFUSED.with_label_values(&[refusal.label()]).inc();
    if let Err(e) = query.reply_err(refusal.reply(why)).wait() {
        eprintln!("bridge: cannot answer {key}: {e}");
    }
}

/// What a forwarder needs.
pub struct Forwarder {
    /// The run's replay config (its service to connect to).
    pub config: ReplayConfig,
    /// Its fingerprint.
    pub fingerprint: u64,
    /// The actor's hello.
    pub hello: Hello,
    /// The bridge's table (to note answers and leave it).
    pub peers: Arc<Peers>,
    /// The bridge's stop signal.
    pub shutdown: Shutdown,
    /// How long to wait for the replay.
    pub wait: Duration,
}

impl Forwarder {
    /// Runs until the peer is dropped from the table or the replay is gone.
    pub fn run(self, admitted: Admitted) {
        let (id, token) = (self.hello.actor_id, self.hello.token);
        let connected = IpcSink::connect_at(
            &self.config,
            self.shutdown.clone(),
            self.wait,
            self.hello.next_seq,
        );
        let mut sink = match connected {
            Ok(sink) => sink,
            Err(error) => {
                let why = format!("the head cannot reach its replay service: {error:#}");
                self.peers.remove(id, token);
                while let Ok(Work::Hello(q) | Work::Chunk(q)) = admitted.work.try_recv() {
                    refuse(&q, Refusal::ReplayUnavailable, &why);
                }
                return;
            }
        };
        let label = id.to_string();
        while let Ok(work) = admitted.work.recv() {
            admitted.busy.store(true, Ordering::Relaxed);
            let alive = match work {
                Work::Hello(q) => {
                    reply_ok(&q, sink.sent().to_le_bytes().to_vec());
                    true
                }
                Work::Chunk(q) => self.chunk(&q, &mut sink, &label),
            };
            admitted.busy.store(false, Ordering::Relaxed);
            self.peers.touch(id, token);
            if !alive {
                self.peers.remove(id, token);
                return;
            }
        }
    }

    /// Forwards one chunk; false when the replay is gone.
    fn chunk(&self, query: &Query, sink: &mut IpcSink, label: &str) -> bool {
        let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
        WIRE_BYTES.inc_by(bytes.len() as u64);
        let decoded = match ActorMessage::decode(&bytes, self.fingerprint) {
            Ok(ActorMessage::Chunk(chunk)) => chunk.transitions().map(|t| (chunk.header, t)),
            Ok(other) => Err(DecodeError::Malformed(format!(
                "a {} message",
                other.service()
            ))),
            Err(error) => Err(error),
        };
        let (chunk, transitions) = match decoded {
            Ok(decoded) => decoded,
            Err(error) => {
                let why = format!("chunk of remote actor {}: {error}", self.hello.actor_id);
                refuse(query, error.refusal(), &why);
                return true;
            }
        };
        let Some(end) = chunk.seq.checked_add(u64::from(chunk.count)) else {
            refuse(query, Refusal::Malformed, "chunk sequence number overflows");
            return true;
        };
        if end <= sink.sent() {
            // A resend of what the replay already has (our answer was lost).
            reply_ok(query, sink.sent().to_le_bytes().to_vec());
            return true;
        }
        if chunk.seq != sink.sent() {
            // Before: it overlaps what was received. After: a chunk before it was lost on
            // the way (the actor keeps several in flight), and taking this one would lose
            // that one for good; the actor says hello again and resends from the gap.
            let (refusal, what) = if chunk.seq < sink.sent() {
                (Refusal::Malformed, "overlaps what was received")
            } else {
                (Refusal::OutOfOrder, "comes after a gap")
            };
            let why = format!(
                "chunk {}..{end} of remote actor {} {what} (received up to {})",
                chunk.seq,
                chunk.actor_id,
                sink.sent()
            );
            refuse(query, refusal, &why);
            return true;
        }
        if let Err(error) = sink.send(&transitions) {
            refuse(query, Refusal::ReplayUnavailable, &format!("{error:#}"));
            return false;
        }
        TRANSITIONS
            .with_label_values(&[label])
            .inc_by(u64::from(chunk.count));
        reply_ok(query, sink.sent().to_le_bytes().to_vec());
        true
    }
}
