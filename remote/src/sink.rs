//! A remote actor's transitions end: chunks to the head's bridge over Zenoh, each
//! answered once the replay has it. Up to `remote.chunks_in_flight` chunks are on
//! their way at once (the bridge takes an actor's chunks in order); the oldest is
//! waited for when the window is full. When the head does not answer (it restarted,
//! or the network broke) the sink says hello again with backoff and resends every
//! chunk in flight with the same sequence numbers; the bridge recognises a resend of
//! what it has.

use std::collections::VecDeque;
use std::sync::Arc;
use std::time::{Duration, Instant};

use unload_replay::fnv1a;
use unload_replay::{Shutdown, Transition, TransitionSink};
use zenoh::bytes::ZBytes;

use super::link::{Answer, Backoff, HeadLink, Pending};
use super::wire::{ActorMessage, Chunk, Hello, MAX_CHUNK, Refusal, actor_key};
use unload_launcher::training_config::TrainConfig;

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
    /// Chunks sent and not answered yet, oldest first.
    in_flight: VecDeque<InFlight>,
    window: usize,
}

/// A chunk on its way to the head.
struct InFlight {
    seq: u64,
    message: ZBytes,
    /// The answer to come (`None`: being resent).
    answer: Option<Pending>,
}

/// How long a stopping sink waits for the answers of its chunks in flight.
const DRAIN: Duration = Duration::from_secs(3);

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
            fingerprint: super::wire::run_fingerprint(config),
            lz4: config.remote.lz4,
            chunk: config.replay.service.actor_chunk.min(MAX_CHUNK),
            request_timeout: Duration::from_secs(config.remote.request_timeout_s),
            wait,
            shutdown,
            in_flight: VecDeque::new(),
            window: config.remote.chunks_in_flight,
        };
        sink.say_hello()?;
        Ok(sink)
    }

    /// Sequence number of the next transition.
    pub fn sent(&self) -> u64 {
        self.hello.next_seq
    }

    /// Says hello until the head admits us (retrying a duplicate id: the old process
    /// of this id is dropped after the head's actor timeout), from the oldest chunk
    /// not answered yet.
    fn say_hello(&mut self) -> anyhow::Result<()> {
        let mut backoff = Backoff::new(self.wait);
        let id = self.hello.actor_id;
        let hello = Hello {
            next_seq: self
                .in_flight
                .front()
                .map_or(self.hello.next_seq, |c| c.seq),
            ..self.hello.clone()
        };
        loop {
            let message = ActorMessage::Hello(hello.clone());
            let bytes = ZBytes::from(message.encode(self.fingerprint));
            let why = match self
                .link
                .request(&message.key(), bytes, self.request_timeout)
            {
                Answer::Ok(_) => {
                    eprintln!("actor {id}: joined the head at {}", self.link.endpoint);
                    return Ok(());
                }
                Answer::Refused(Some(refusal), why) if refusal.is_fatal() => {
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

impl ZenohSink {
    /// Waits for the oldest chunk's answer. On silence or a refusal that joining
    /// again mends, says hello again and resends every chunk in flight, oldest first.
    fn settle_oldest(&mut self) -> anyhow::Result<()> {
        loop {
            let oldest = self.in_flight.front_mut().expect("a chunk is in flight");
            let answer = oldest
                .answer
                .take()
                .map_or(Answer::Silent, |a| a.answer_unless(&self.shutdown));
            match answer {
                Answer::Ok(_) => {
                    self.in_flight.pop_front();
                    return Ok(());
                }
                Answer::Refused(
                    Some(Refusal::UnknownActor | Refusal::ReplayUnavailable | Refusal::OutOfOrder),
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
                self.hello.next_seq - self.in_flight.front().map_or(0, |c| c.seq)
            );
            self.say_hello()?;
            for chunk in &mut self.in_flight {
                chunk.answer = Some(self.link.ask(
                    &actor_key(self.hello.actor_id, "chunk"),
                    chunk.message.clone(),
                    self.request_timeout,
                ));
            }
        }
    }
}

impl TransitionSink for ZenohSink {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        for chunk in transitions.chunks(self.chunk) {
            let seq = self.hello.next_seq;
            let chunk_message =
                ActorMessage::Chunk(Chunk::pack(self.hello.token, seq, chunk, self.lz4));
            let message = ZBytes::from(chunk_message.encode(self.fingerprint));
            let answer = self
                .link
                .ask(&chunk_message.key(), message.clone(), self.request_timeout);
            self.in_flight.push_back(InFlight {
                seq,
                message,
                answer: Some(answer),
            });
            self.hello.next_seq += chunk.len() as u64;
            while self.in_flight.len() >= self.window {
                self.settle_oldest()?;
            }
        }
        Ok(())
    }
}

impl Drop for ZenohSink {
    /// Waits (at most `DRAIN`) for the chunks in flight to be answered, so a stopping
    /// actor delivers what it sent; none is resent.
    fn drop(&mut self) {
        let deadline = Instant::now() + DRAIN;
        let mut lost = 0;
        for chunk in self.in_flight.drain(..) {
            let delivered = chunk
                .answer
                .map(|a| a.answer_by(Some(deadline)))
                .is_some_and(|a| matches!(a, Answer::Ok(_)));
            lost += u64::from(!delivered);
        }
        if lost > 0 {
            eprintln!(
                "actor {}: {lost} chunks in flight were not confirmed by the head as it stopped",
                self.hello.actor_id
            );
        }
    }
}
