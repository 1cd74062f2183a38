//! A remote actor's transitions end: chunks to the head's bridge over Zenoh, each
//! answered once the replay has it. When the head does not answer (it restarted, or
//! the network broke) the sink says hello again with backoff and resends the chunk
//! with the same sequence numbers; the bridge recognises a resend of what it has.

use std::sync::Arc;
use std::time::Duration;

use unload_replay::transport::ipc::{config_fingerprint, fnv1a};
use unload_replay::{Shutdown, Transition, TransitionSink};
use zenoh::bytes::ZBytes;

use super::link::{Answer, Backoff, HeadLink};
use super::wire::{Hello, MAX_CHUNK, Refusal, encode_chunk, encode_hello};
use crate::training_config::TrainConfig;

/// A remote actor's [`TransitionSink`].
pub struct ZenohSink {
    link: Arc<HeadLink>,
    hello: Hello,
    fingerprint: u64,
    lz4: bool,
    chunk: usize,
    request_timeout: Duration,
    /// How long to keep trying to reach the head.
    wait: Duration,
    shutdown: Shutdown,
}

impl ZenohSink {
    /// Joins the head as actor `id` (its `/metrics` at `metrics`, may be empty),
    /// waiting up to `wait`; a head with another config refuses us (an error).
    pub fn connect(
        link: Arc<HeadLink>,
        config: &TrainConfig,
        id: u32,
        metrics: String,
        shutdown: Shutdown,
        wait: Duration,
    ) -> anyhow::Result<Self> {
        let mut sink = Self {
            link,
            hello: Hello {
                actor_id: id,
                token: process_token(),
                next_seq: 0,
                metrics,
            },
            fingerprint: config_fingerprint(&config.replay),
            lz4: config.remote.lz4,
            chunk: config.replay.service.actor_chunk.min(MAX_CHUNK),
            request_timeout: Duration::from_secs(config.remote.request_timeout_s),
            wait,
            shutdown,
        };
        sink.say_hello()?;
        Ok(sink)
    }

    /// Sequence number of the next transition.
    pub fn sent(&self) -> u64 {
        self.hello.next_seq
    }

    /// Says hello until the head admits us (retrying a duplicate id: the old process
    /// of this id is dropped after the head's actor timeout).
    fn say_hello(&mut self) -> anyhow::Result<()> {
        let mut backoff = Backoff::new(self.wait);
        let id = self.hello.actor_id;
        loop {
            let message = ZBytes::from(encode_hello(self.fingerprint, &self.hello));
            let why = match self.link.request("hello", message, self.request_timeout) {
                Answer::Ok(_) => {
                    eprintln!("actor {id}: joined the head at {}", self.link.endpoint);
                    return Ok(());
                }
                Answer::Refused(Some(Refusal::ConfigMismatch), why) => {
                    anyhow::bail!("the head refused actor {id}: {why}")
                }
                Answer::Refused(_, why) => format!("the head refused actor {id}: {why}"),
                Answer::Silent => format!("the head at {} does not answer", self.link.endpoint),
            };
            eprintln!("actor {id}: {why}; retrying");
            backoff.wait(&self.shutdown, &why)?;
        }
    }
}

/// A token that tells this process from any other (pid and start time).
pub(super) fn process_token() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default()
        .as_nanos();
    fnv1a(format!("{} {nanos}", std::process::id()).as_bytes())
}

impl TransitionSink for ZenohSink {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        for chunk in transitions.chunks(self.chunk) {
            let message = ZBytes::from(encode_chunk(
                self.fingerprint,
                self.hello.token,
                self.hello.next_seq,
                chunk,
                self.lz4,
            ));
            loop {
                match self
                    .link
                    .request("chunk", message.clone(), self.request_timeout)
                {
                    Answer::Ok(_) => break,
                    Answer::Refused(
                        Some(Refusal::UnknownActor | Refusal::ReplayUnavailable),
                        why,
                    )
                    | Answer::Refused(None, why) => {
                        eprintln!("actor {}: {why}; joining again", self.hello.actor_id)
                    }
                    Answer::Refused(Some(refusal), why) => {
                        anyhow::bail!(
                            "the head refused our transitions ({}): {why}",
                            refusal.label()
                        )
                    }
                    Answer::Silent => eprintln!(
                        "actor {}: the head did not answer a chunk within {:?}; reconnecting",
                        self.hello.actor_id, self.request_timeout
                    ),
                }
                anyhow::ensure!(
                    !self.shutdown.requested(),
                    "stopped; {} transitions were not delivered",
                    chunk.len()
                );
                self.say_hello()?;
            }
            self.hello.next_seq += chunk.len() as u64;
        }
        Ok(())
    }
}
