//! The head's Zenoh bridge (`unload bridge`): one Zenoh router session with four
//! queryables under [`super::PREFIX`]:
//! - `config`: the run's config file as written by the launcher (a remote actor acts
//!   with exactly the head's config, and its fingerprint proves it);
//! - `actor/ID/hello`: admits remote actor ID (unique id, same config fingerprint) and
//!   starts its forwarder (an iceoryx2 sink into the replay);
//! - `actor/ID/chunk`: a chunk of transitions, routed to its actor's forwarder;
//! - `weights`: the newest weights the learner published over iceoryx2, re-encoded
//!   once per version (bf16 unless asked for fp32); only sent when newer.
//!
//! With `remote_learner` it also serves a remote learner ([`super::learner_host`]).
//! On TLS each peer's certificate says which of these it may ask
//! ([`super::access`]); a message under one actor id that names another is refused
//! as `forbidden`.
//!
//! Silent remote actors are dropped after `remote.actor_timeout_s`. A bad message is
//! refused, logged and counted (`bridge_refused_total{reason}`); the bridge goes on.

use std::sync::Arc;
use std::thread;
use std::time::Duration;

use serde::Serialize;
use unload_networks::PolicyWeights;
use unload_replay::Shutdown;
use zenoh::Wait;
use zenoh::query::Query;

use super::bridge_metrics::{ACTORS, DROPPED, WEIGHTS_SERVED};
use super::forwarder::{Forwarder, refuse, reply_ok};
use super::learner_host::{LEARNER_KEYS, LearnerHost};
use super::peers::Peers;
use super::queries::{Queries, serve_queries};
use super::wire::{ActorMessage, DecodeError, Refusal, actor_key, key_actor_id};
use unload_actors::weights_source::WeightsSource;
use unload_launcher::training_config::TrainConfig;
use unload_launcher::weights_ipc::IpcWeightsIn;
use unload_launcher::zenoh_link::ZenohLink;
use unload_types::Shown;

/// Refuses a run whose largest batch, `replay.service.max_batch`, would not travel to
/// a remote learner in one message; the error says the largest that does. `unload train
/// --remote-learner` and `unload bridge --remote-learner` check it before they start.
pub fn check_batches_fit(max_batch: usize) -> anyhow::Result<()> {
    let fits = |n: usize| {
        super::wire::batch_answer_bytes(n) + super::ZENOH_OVERHEAD <= super::MAX_MESSAGE_BYTES
    };
    if fits(max_batch) {
        return Ok(());
    }
    let largest = (1..max_batch).rev().find(|&n| fits(n)).unwrap_or(0);
    anyhow::bail!(
        "replay.service.max_batch = {max_batch}: a batch that large ({} bytes) does not fit \
         one message to a remote learner ({} bytes); set max_batch (and learner.batch_size) to \
         at most {largest}",
        super::wire::batch_answer_bytes(max_batch),
        super::MAX_MESSAGE_BYTES
    )
}

/// What the bridge did, printed when it stops.
#[derive(Clone, Debug, Default, Serialize)]
pub struct BridgeSummary {
    /// Remote actors still connected at the end.
    pub remote_actors: usize,
}

/// Everything the queryable threads share.
struct Head {
    config: TrainConfig,
    config_text: String,
    fingerprint: u64,
    peers: Arc<Peers>,
    shutdown: Shutdown,
    wait: Duration,
}

/// Runs the bridge on `endpoint` for the run whose config file holds `config_text`
/// until `shutdown`; waits up to `wait` for the replay when a remote actor joins.
/// With `remote_learner` it serves a remote learner too (the head runs none).
pub fn run_bridge(
    config_text: String,
    link: &ZenohLink,
    remote_learner: bool,
    shutdown: &Shutdown,
    wait: Duration,
) -> anyhow::Result<BridgeSummary> {
    let config = TrainConfig::from_toml(&config_text)?;
    let (local, max_actors) = (config.schedule.actors, config.replay.service.max_actors);
    // Any id a certificate can name; the peer table admits at most max_actors less
    // the local ones at a time.
    let remote_ids = local..unload_replay::config::MAX_ACTORS as u32;
    let access = super::access::access_control(link.protocol, remote_ids, remote_learner);
    // Zenoh's limit is on a whole message, its own headers included.
    let largest = if remote_learner {
        super::MAX_MESSAGE_BYTES
    } else {
        ActorMessage::largest("chunk").unwrap_or_default() + super::ZENOH_OVERHEAD
    };
    let session = super::listen(link, largest, access)?;
    let head = Arc::new(Head {
        fingerprint: super::wire::run_fingerprint(&config),
        peers: Arc::new(Peers::new(
            local,
            max_actors.saturating_sub(local as usize),
            Duration::from_secs(config.remote.actor_timeout_s),
        )),
        config,
        config_text,
        shutdown: shutdown.clone(),
        wait,
    });
    let declare = |service: &str| {
        session
            .declare_queryable(super::key(service))
            .wait()
            .map_err(|e| anyhow::anyhow!("cannot declare {}: {e}", super::key(service)))
    };
    let (config_q, hello_q, chunk_q, weights_q) = (
        declare("config")?,
        declare(&actor_key("*", "hello"))?,
        declare(&actor_key("*", "chunk"))?,
        declare("weights")?,
    );
    eprintln!(
        "bridge: listening on {} for remote actors (config fingerprint {:016x})",
        link.endpoint, head.fingerprint
    );
    let mut threads = vec![
        spawn_loop("config", config_q, head.clone(), |head, q| {
            reply_ok(&q, head.config_text.clone().into_bytes());
        }),
        spawn_loop("hello", hello_q, head.clone(), hello),
        spawn_loop("chunk", chunk_q, head.clone(), chunk),
        spawn_weights(weights_q, head.clone()),
    ];
    if remote_learner {
        let (queryable, head) = (declare(LEARNER_KEYS)?, head.clone());
        threads.push(named("bridge-learner".into(), move || {
            serve_learner(queryable, &head)
        }));
        eprintln!("bridge: serving a remote learner (this head runs none)");
    }
    while !shutdown.requested() {
        for (id, silent) in head.peers.drop_silent() {
            eprintln!(
                "bridge: remote actor {id} silent for {:.1} s (remote.actor_timeout_s = {}); dropped, its id is free again",
                silent.as_secs_f64(),
                head.config.remote.actor_timeout_s
            );
            DROPPED.inc();
        }
        ACTORS.set(head.peers.count() as i64);
        thread::sleep(Duration::from_millis(200));
    }
    let summary = BridgeSummary {
        remote_actors: head.peers.count(),
    };
    head.peers.clear();
    for thread in threads {
        let _ = thread.join();
    }
    let _ = session.close().wait();
    Ok(summary)
}

/// A thread answering `queryable`'s queries with `handle` until shutdown.
fn spawn_loop(
    name: &'static str,
    queryable: Queries,
    head: Arc<Head>,
    handle: fn(&Arc<Head>, Query),
) -> thread::JoinHandle<()> {
    named(format!("bridge-{name}"), move || {
        serve_queries(name, &queryable, &head.shutdown, |query| {
            if let Some(query) = query {
                handle(&head, query);
            }
        });
    })
}

/// Whether `query`'s payload is larger than `service`'s largest valid message; such a
/// query is refused before its payload is copied.
fn oversized(query: &Query, service: &str) -> bool {
    let size = query.payload().map_or(0, |p| p.len());
    let largest = ActorMessage::largest(service).unwrap_or(0);
    if size <= largest {
        return false;
    }
    let why =
        format!("{service}: a message of {size} bytes; the largest valid one is {largest} bytes");
    refuse(query, Refusal::Malformed, &why);
    true
}

/// The payload of a query to `service`, copied; `None` once it is refused as oversized.
fn payload(query: &Query, service: &str) -> Option<Vec<u8>> {
    (!oversized(query, service)).then(|| {
        query
            .payload()
            .map(|p| p.to_bytes().into_owned())
            .unwrap_or_default()
    })
}

/// The message of `bytes`, a query to `service`; `None` once the query is refused.
/// A message whose actor id is not the one of its key is forbidden: the head's access
/// control lets a certificate send only under its own id's key.
fn decoded<'a>(
    head: &Head,
    query: &Query,
    service: &str,
    bytes: &'a [u8],
) -> Option<ActorMessage<'a>> {
    let error = match ActorMessage::decode(bytes, head.fingerprint) {
        Ok(message) if message.actor_id() != key_actor_id(query.key_expr().as_str()) => {
            let why = format!(
                "{service}: a message of actor {} sent under the key {}",
                message
                    .actor_id()
                    .map_or("none".into(), |id| id.to_string()),
                Shown(query.key_expr().as_str())
            );
            refuse(query, Refusal::Forbidden, &why);
            return None;
        }
        Ok(message) if message.service() == service => return Some(message),
        Ok(message) => DecodeError::Malformed(format!(
            "a {} message sent to the {service} service",
            message.service()
        )),
        Err(error) => error,
    };
    refuse(query, error.refusal(), &format!("{service}: {error}"));
    None
}

fn hello(head: &Arc<Head>, query: Query) {
    let Some(bytes) = payload(&query, "hello") else {
        return;
    };
    let Some(ActorMessage::Hello(hello)) = decoded(head, &query, "hello", &bytes) else {
        return;
    };
    let who = format!("remote actor {}", hello.actor_id);
    let admitted = match head.peers.admit(&hello, query) {
        Ok(admitted) => admitted,
        Err(refused) => {
            let (refusal, why, query) = *refused;
            return refuse(&query, refusal, &format!("{who}: {why}"));
        }
    };
    let Some(admitted) = admitted else { return };
    eprintln!("bridge: {who} joined at sequence number {}", hello.next_seq);
    if !hello.metrics.is_empty() {
        // The launcher lists it in prometheus-targets.json.
        eprintln!(
            "remote actor {} {}",
            hello.actor_id,
            unload_launcher::supervisor::metrics_line(&hello.metrics)
        );
    }
    let forwarder = Forwarder {
        config: head.config.replay.clone(),
        fingerprint: head.fingerprint,
        hello,
        peers: head.peers.clone(),
        shutdown: head.shutdown.clone(),
        wait: head.wait,
    };
    named(
        format!("bridge-actor-{}", forwarder.hello.actor_id),
        move || forwarder.run(admitted),
    );
}

fn chunk(head: &Arc<Head>, query: Query) {
    // Only the header is read here, where the payload lies; the actor's forwarder
    // decodes the transitions.
    let chunk = {
        if oversized(&query, "chunk") {
            return;
        }
        let bytes = query.payload().map(|p| p.to_bytes()).unwrap_or_default();
        match decoded(head, &query, "chunk", &bytes) {
            Some(ActorMessage::Chunk(chunk)) => chunk.header,
            _ => return,
        }
    };
    if let Err(query) = head.peers.route(chunk.actor_id, chunk.token, query) {
        let why = format!(
            "remote actor {} is not connected (the head restarted or dropped it): say hello again",
            chunk.actor_id
        );
        refuse(&query, Refusal::UnknownActor, &why);
    }
}

/// Serves a remote learner on `queryable` (this thread owns the replay's learner
/// interface).
fn serve_learner(queryable: Queries, head: &Head) {
    match LearnerHost::new(head.config.clone(), head.shutdown.clone(), head.wait) {
        Ok(host) => host.serve(queryable),
        Err(error) => eprintln!("bridge: cannot serve a remote learner: {error:#}"),
    }
}

/// Starts a thread called `name`.
fn named(name: String, run: impl FnOnce() + Send + 'static) -> thread::JoinHandle<()> {
    thread::Builder::new()
        .name(name)
        .spawn(run)
        .expect("thread starts")
}

/// The weights queryable's thread: it owns the iceoryx2 weights subscriber.
fn spawn_weights(queryable: Queries, head: Arc<Head>) -> thread::JoinHandle<()> {
    named("bridge-weights".into(), move || {
        let source = match IpcWeightsIn::open(&head.config.replay.service) {
            Ok(source) => source,
            Err(error) => {
                eprintln!("bridge: cannot subscribe to the learner's weights: {error:#}");
                return;
            }
        };
        let mut cache = WeightsCache::default();
        serve_queries("weights", &queryable, &head.shutdown, |query| {
            if let Some(query) = query {
                cache.answer(&head, &source, &query);
            }
        });
    })
}

/// The newest weights and their encodings, made once per version.
#[derive(Default)]
struct WeightsCache {
    newest: Option<Arc<PolicyWeights>>,
    bf16: Option<Arc<Vec<u8>>>,
    fp32: Option<Arc<Vec<u8>>>,
}

impl WeightsCache {
    fn answer(&mut self, head: &Head, source: &IpcWeightsIn, query: &Query) {
        let Some(bytes) = payload(query, "weights") else {
            return;
        };
        let Some(ActorMessage::WeightsRequest(request)) = decoded(head, query, "weights", &bytes)
        else {
            return;
        };
        let have = self.newest.as_ref().map_or(u64::MAX, |w| w.version);
        match source.newer_than(have) {
            Ok(Some(newer)) => {
                self.newest = Some(newer);
                self.bf16 = None;
                self.fp32 = None;
            }
            Ok(None) => {}
            Err(error) => eprintln!("bridge: the learner's weights cannot be read: {error:#}"),
        }
        let Some(newest) = self.newest.clone().filter(|w| w.version != request.have) else {
            // Nothing newer: an empty answer.
            return reply_ok(query, Vec::new());
        };
        let encoded = if request.fp32 {
            self.fp32.get_or_insert_with(|| Arc::new(newest.to_bytes()))
        } else {
            self.bf16
                .get_or_insert_with(|| Arc::new(newest.to_bytes_bf16()))
        };
        WEIGHTS_SERVED.inc();
        reply_ok(query, encoded.as_ref().clone());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_head_refuses_batches_too_large_for_a_remote_learner() {
        check_batches_fit(256).unwrap();
        let error = check_batches_fit(4096).unwrap_err().to_string();
        let largest: usize = error.rsplit(' ').next().unwrap().parse().unwrap();
        assert!(error.contains("replay.service.max_batch = 4096"), "{error}");
        check_batches_fit(largest).unwrap();
        assert!(check_batches_fit(largest + 1).is_err());
    }
}
