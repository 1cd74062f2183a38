//! Actor end: publishes transitions to the replay service, and reconnects (same
//! sequence numbering) when the service restarts.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, SendError};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSub;

use super::Svc;
use super::messages::{Ack, ChunkHeader, STATUS_CONFIG_MISMATCH};
use super::services::{Services, deliver, has_subscribers, resend_until_answered, token};
use crate::config::ReplayConfig;
use crate::{Shutdown, Transition, TransitionSink};

/// Actor end: publishes transitions to the replay service.
pub struct IpcSink {
    services: Services,
    /// This sink's own transitions service (the replay subscribes on our hello).
    transitions: PubSub<Svc, [Transition], ChunkHeader>,
    publisher: Publisher<Svc, [Transition], ChunkHeader>,
    control: Publisher<Svc, ChunkHeader, ()>,
    acks: Subscriber<Svc, Ack, ()>,
    sender: u64,
    seq: u64,
    fingerprint: u64,
    /// How long to wait for a (restarted) service to answer.
    timeout: Duration,
    shutdown: Shutdown,
    reconnects: u64,
    /// Times it found the replay gone and began to wait for it.
    replay_waits: Arc<AtomicU64>,
}

impl IpcSink {
    /// Connects to the replay service of `config` (waiting up to `timeout` for it to
    /// answer a hello; the same bound applies when it restarts later). A replay whose
    /// config differs in what matters refuses the connection.
    pub fn connect(
        config: &ReplayConfig,
        shutdown: Shutdown,
        timeout: Duration,
    ) -> anyhow::Result<Self> {
        Self::connect_at(config, shutdown, timeout, 0)
    }

    /// [`IpcSink::connect`] for a sender whose next transition has sequence number
    /// `seq` (a bridge forwarding a remote actor that already sent `seq`).
    pub fn connect_at(
        config: &ReplayConfig,
        shutdown: Shutdown,
        timeout: Duration,
        seq: u64,
    ) -> anyhow::Result<Self> {
        let services = Services::open(&config.service)?;
        let name = &config.service.name;
        let sender = token();
        let transitions = services.transitions(sender)?;
        let publisher = services
            .give_up_after(
                transitions
                    .publisher_builder()
                    .initial_max_slice_len(config.service.actor_chunk),
                BackpressureAction::DiscardDataAndFail,
            )
            .create()
            .map_err(|e| anyhow::anyhow!("cannot publish to {name}/transitions: {e:?}"))?;
        let control = services
            .control
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("cannot publish to {name}/control: {e:?}"))?;
        let acks = services
            .acks
            .subscriber_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("cannot subscribe to {name}/acks: {e:?}"))?;
        let mut sink = Self {
            services,
            transitions,
            publisher,
            control,
            acks,
            sender,
            seq,
            fingerprint: super::config_fingerprint(config),
            timeout,
            shutdown,
            reconnects: 0,
            replay_waits: Arc::default(),
        };
        sink.handshake()?;
        Ok(sink)
    }

    /// Whether the replay takes our transitions (it subscribes when it answers our hello).
    fn service_alive(&self) -> bool {
        has_subscribers(&self.transitions)
    }

    /// Whether a replay serves this name (it reads hellos on `control`).
    fn replay_running(&self) -> bool {
        has_subscribers(&self.services.control)
    }

    /// Sends `kind` on `control` until the service acks with at least `received`.
    fn round_trip(&mut self, kind: u64, received: u64, timeout: Duration) -> anyhow::Result<bool> {
        let header = ChunkHeader {
            sender: self.sender,
            seq: self.seq,
            kind,
            config: self.fingerprint,
        };
        let answer = resend_until_answered(
            timeout,
            || {
                // Lossy service: a full queue drops the oldest; we repeat anyway.
                let _ = self.control.send_copy(header);
                self.services.replay_wake.notify();
                Ok(())
            },
            || {
                while let Some(ack) = self
                    .acks
                    .receive()
                    .map_err(|e| anyhow::anyhow!("ack receive failed: {e:?}"))?
                {
                    if ack.sender != header.sender {
                        continue;
                    }
                    if ack.status == STATUS_CONFIG_MISMATCH {
                        return Ok(Some(Err(ack.config)));
                    }
                    if ack.received >= received {
                        return Ok(Some(Ok(())));
                    }
                }
                Ok(None)
            },
        )?;
        match answer {
            None => Ok(false),
            Some(Ok(())) => Ok(true),
            Some(Err(theirs)) => anyhow::bail!(
                "the replay service {} refused this actor: its config (fingerprint {theirs:016x}) differs from ours ({:016x}) in the replay, rate limiter, transport sizes or observation layout; start every role from the same config (the launcher writes DIR/config.toml)",
                self.services.config.name,
                self.fingerprint
            ),
        }
    }

    fn handshake(&mut self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.round_trip(ChunkHeader::HELLO, 0, self.timeout)?,
            "no replay service answered on {} within {:?}; start `unload replay` with the same service.name",
            self.services.config.name,
            self.timeout
        );
        Ok(())
    }

    /// Waits for a restarted service (up to the connect timeout) and shakes hands
    /// again; what the old one had queued is lost (counted by nobody: the new service
    /// starts counting at our current sequence number).
    fn reconnect(&mut self) -> anyhow::Result<()> {
        let deadline = Instant::now() + self.timeout;
        self.replay_waits.fetch_add(1, Ordering::SeqCst);
        eprintln!(
            "actor sink: the replay service {} is gone; waiting up to {:?} for it to come back",
            self.services.config.name, self.timeout
        );
        while !self.replay_running() {
            anyhow::ensure!(
                !self.shutdown.requested(),
                "stopped while waiting for the replay service"
            );
            anyhow::ensure!(
                Instant::now() < deadline,
                "the replay service {} did not come back within {:?}",
                self.services.config.name,
                self.timeout
            );
            self.services.cleanup_dead_nodes();
            std::thread::sleep(Duration::from_millis(20));
        }
        self.handshake()?;
        self.reconnects += 1;
        Ok(())
    }

    /// Waits until the service has received everything sent so far.
    pub fn flush(&mut self, timeout: Duration) -> anyhow::Result<()> {
        let seq = self.seq;
        anyhow::ensure!(
            self.round_trip(ChunkHeader::FLUSH, seq, timeout)?,
            "the replay service did not confirm {seq} transitions within {timeout:?}"
        );
        Ok(())
    }

    /// Sequence number of the next transition (transitions sent so far, from the
    /// first sequence number).
    pub fn sent(&self) -> u64 {
        self.seq
    }

    /// Times this sink reconnected to a restarted service.
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    /// The count of times this sink found its replay gone and began to wait for it,
    /// which another thread can watch.
    pub fn replay_waits(&self) -> Arc<AtomicU64> {
        self.replay_waits.clone()
    }
}

impl TransitionSink for IpcSink {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        for chunk in transitions.chunks(self.services.config.actor_chunk) {
            loop {
                let header = ChunkHeader {
                    sender: self.sender,
                    seq: self.seq,
                    kind: ChunkHeader::DATA,
                    config: self.fingerprint,
                };
                let publisher = &self.publisher;
                // A blocked actor (the rate limiter holds inserts back) still stops.
                let waiting = || self.service_alive() && !self.shutdown.requested();
                let delivered = deliver(&self.services, &waiting, || {
                    let mut sample = publisher
                        .loan_slice_uninit(chunk.len())
                        .map_err(SendError::LoanError)?;
                    *sample.user_header_mut() = header;
                    sample.write_from_slice(chunk).send()
                })?;
                if delivered {
                    break;
                }
                anyhow::ensure!(
                    !self.shutdown.requested(),
                    "stopped; {} transitions were not delivered",
                    chunk.len()
                );
                self.reconnect()?;
            }
            self.seq += chunk.len() as u64;
        }
        Ok(())
    }
}
