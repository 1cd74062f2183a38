//! Service end of the iceoryx2 transport: takes transitions, answers hellos,
//! flushes and sample requests, and refuses peers whose config differs.

use std::collections::{HashMap, VecDeque};
use std::mem::MaybeUninit;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, SendError};
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSub;

use super::Svc;
use super::messages::{
    Ack, BatchHeader, BatchItem, ChunkHeader, PriorityUpdate, RequestMsg, STATUS_CONFIG_MISMATCH,
    STATUS_OK, STATUS_TOO_LARGE,
};
use super::services::{Services, has_subscribers, nap, send_header_only, token};
use crate::ReplayProgress;
use crate::config::ReplayConfig;
use crate::prioritized_replay::{BatchWriter, SampledTransition};
use crate::transport::{SampleRequest, ServerTransport};
use crate::{OBS_BYTES, SampleKey, Transition};

/// A sender not heard from for this long is forgotten (its counts restart if it
/// comes back, which only matters for loss accounting of a paused actor).
const FORGET_AFTER: Duration = Duration::from_secs(600);
/// Sample requests kept waiting at most (the learner has one or two in flight).
const MAX_QUEUED_REQUESTS: usize = 16;

/// What the service knows about one actor connection.
struct SenderState {
    /// Sequence number of the next expected transition.
    next: u64,
    /// The sender's sequence number when first seen plus the transitions received
    /// since: what an ack confirms (a restarted replay, or one that forgot a paused
    /// sender, starts counting at the sender's number).
    received: u64,
    last_seen: Instant,
    /// The sender's own transitions service and our subscription to it.
    intake: Subscriber<Svc, [Transition], ChunkHeader>,
    service: PubSub<Svc, [Transition], ChunkHeader>,
}

/// Service end of the iceoryx2 transport.
pub struct IpcServer {
    services: Services,
    control: Subscriber<Svc, ChunkHeader, ()>,
    acks: Publisher<Svc, Ack, ()>,
    requests: Subscriber<Svc, RequestMsg, ()>,
    updates: Subscriber<Svc, [PriorityUpdate], ()>,
    batches: Publisher<Svc, [BatchItem], BatchHeader>,
    /// Woken by every send to us.
    wake: Listener<Svc>,
    senders: HashMap<u64, SenderState>,
    /// Senders in the order their transitions are taken, one chunk each in turn.
    order: Vec<u64>,
    turn: usize,
    queued: VecDeque<SampleRequest>,
    /// Flushes that asked for more than had been taken: answered again once it is in
    /// (a flush usually comes before the replay has taken the chunks sent just ahead).
    flushes: Vec<ChunkHeader>,
    lost: u64,
    refused: u64,
    fingerprint: u64,
    incarnation: u64,
    keys: Vec<SampleKey>,
    priorities: Vec<f32>,
}

impl IpcServer {
    /// Opens (or creates) the services named in `config` and subscribes as the
    /// replay. Refused when another live replay serves the same name.
    pub fn bind(config: &ReplayConfig) -> anyhow::Result<Self> {
        let service = &config.service;
        let services = Services::open(service)?;
        anyhow::ensure!(
            !has_subscribers(&services.control),
            "another replay service is already serving {}: stop it, or give this one another service.name (--name)",
            service.name
        );
        let busy = |what: &str, e: &dyn std::fmt::Debug| {
            anyhow::anyhow!(
                "cannot {what} on {}: {e:?} (is another replay service running with this service.name?)",
                service.name
            )
        };
        let control = services
            .control
            .subscriber_builder()
            .create()
            .map_err(|e| busy("receive hellos", &e))?;
        let acks = services
            .acks
            .publisher_builder()
            .max_loaned_samples(1)
            .create()
            .map_err(|e| busy("send acks", &e))?;
        let requests = services
            .requests
            .subscriber_builder()
            .create()
            .map_err(|e| busy("receive requests", &e))?;
        let updates = services
            .updates
            .subscriber_builder()
            .create()
            .map_err(|e| busy("receive updates", &e))?;
        let batches = services
            .give_up_after(
                services
                    .batches
                    .publisher_builder()
                    .initial_max_slice_len(service.max_batch),
                // A learner that stopped reading (or was killed) loses the batch, nothing else.
                BackpressureAction::DiscardData,
            )
            .create()
            .map_err(|e| busy("send batches", &e))?;
        let wake = services.replay_wake.listener()?;
        Ok(Self {
            wake,
            control,
            acks,
            requests,
            updates,
            batches,
            senders: HashMap::new(),
            order: Vec::new(),
            turn: 0,
            queued: VecDeque::new(),
            flushes: Vec::new(),
            lost: 0,
            refused: 0,
            fingerprint: super::config_fingerprint(config),
            incarnation: token(),
            keys: Vec::new(),
            priorities: Vec::new(),
            services,
        })
    }

    /// Chunks and requests refused because the peer's config differs.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// The state of the sender of `header`, subscribing to its transitions service
    /// when it is new (before its hello is acked, so nothing it sends is missed).
    fn sender(&mut self, header: &ChunkHeader) -> anyhow::Result<&mut SenderState> {
        if !self.senders.contains_key(&header.sender) {
            let service = self.services.transitions(header.sender)?;
            let intake = service
                .subscriber_builder()
                .buffer_size(self.services.config.actor_queue)
                .create()
                .map_err(|e| anyhow::anyhow!("cannot receive an actor's transitions: {e:?}"))?;
            self.order.push(header.sender);
            self.senders.insert(
                header.sender,
                SenderState {
                    next: header.seq,
                    received: header.seq,
                    last_seen: Instant::now(),
                    intake,
                    service,
                },
            );
        }
        let state = self
            .senders
            .get_mut(&header.sender)
            .expect("inserted above");
        state.last_seen = Instant::now();
        Ok(state)
    }

    fn header(&self, request_id: u64, status: u64, progress: ReplayProgress) -> BatchHeader {
        BatchHeader {
            request_id,
            status,
            incarnation: self.incarnation,
            config: self.fingerprint,
            inserts: progress.inserts,
            episodes: progress.episodes,
        }
    }

    /// Answers `request_id` with no items and `status`.
    fn answer_empty(&self, request_id: u64, status: u64) -> anyhow::Result<()> {
        let header = self.header(request_id, status, ReplayProgress::default());
        let sent = send_header_only(&self.batches, header)
            .map_err(|e| anyhow::anyhow!("cannot loan an empty batch: {e:?}"))?;
        self.services.learner_wake.notify();
        match sent {
            Ok(_) | Err(SendError::UnableToDeliver) => Ok(()),
            Err(e) => Err(anyhow::anyhow!("cannot send an answer: {e:?}")),
        }
    }
}

impl ServerTransport for IpcServer {
    fn receive_transitions(
        &mut self,
        insert: &mut dyn FnMut(&[Transition]),
    ) -> anyhow::Result<usize> {
        // One chunk from the next sender (in turn) that has one.
        for step in 0..self.order.len() {
            let at = (self.turn + step) % self.order.len();
            let Some(state) = self.senders.get_mut(&self.order[at]) else {
                continue;
            };
            let sample = match state.intake.receive() {
                Ok(Some(sample)) => sample,
                // Nothing, or a peer's connection went bad (e.g. killed mid-send).
                Ok(None) | Err(_) => continue,
            };
            self.turn = at + 1;
            state.last_seen = Instant::now();
            let header = *sample.user_header();
            let payload = sample.payload();
            let len = payload.len() as u64;
            // A chunk with another config, from before what we already have (a
            // replayed or forged sequence number), or whose numbers would overflow is
            // refused.
            let next = header.seq.checked_add(len).filter(|_| {
                header.seq >= state.next
                    && header.config == self.fingerprint
                    && header.kind == ChunkHeader::DATA
            });
            let Some(next) = next else {
                self.refused += 1;
                continue;
            };
            let gap = header.seq - state.next;
            state.next = next;
            state.received = state.received.saturating_add(len);
            self.lost = self.lost.saturating_add(gap);
            insert(payload);
            return Ok(payload.len());
        }
        Ok(0)
    }

    fn answer_control(&mut self) -> anyhow::Result<bool> {
        let mut any = false;
        let (senders, acks, config) = (&self.senders, &self.acks, self.fingerprint);
        self.flushes
            .retain(|flush| match senders.get(&flush.sender) {
                Some(state) if state.received >= flush.seq => {
                    any = true;
                    let _ = acks.send_copy(Ack {
                        sender: flush.sender,
                        received: state.received,
                        status: STATUS_OK,
                        config,
                    });
                    false
                }
                Some(_) => true,
                None => false,
            });
        while let Ok(Some(sample)) = self.control.receive() {
            any = true;
            let header = *sample.payload();
            let (received, status) = if header.config == self.fingerprint {
                (self.sender(&header)?.received, STATUS_OK)
            } else {
                self.refused += 1;
                eprintln!(
                    "replay: refused an actor whose config fingerprint {:016x} is not ours ({:016x})",
                    header.config, self.fingerprint
                );
                (0, STATUS_CONFIG_MISMATCH)
            };
            if header.kind == ChunkHeader::FLUSH && status == STATUS_OK && received < header.seq {
                self.flushes.retain(|f| f.sender != header.sender);
                self.flushes.push(header);
            }
            // Lossy service: never blocks; the actor repeats its hello/flush.
            let _ = self.acks.send_copy(Ack {
                sender: header.sender,
                received,
                status,
                config: self.fingerprint,
            });
        }
        while let Ok(Some(sample)) = self.requests.receive() {
            any = true;
            let msg = *sample.payload();
            if msg.config != self.fingerprint {
                self.refused += 1;
                self.answer_empty(msg.id, STATUS_CONFIG_MISMATCH)?;
            } else if msg.batch_size == 0 {
                self.answer_empty(msg.id, STATUS_OK)?;
            } else if msg.batch_size > self.services.config.max_batch as u64 {
                self.answer_empty(msg.id, STATUS_TOO_LARGE)?;
            } else {
                // Full: the oldest requests are those of learners that went away.
                if self.queued.len() == MAX_QUEUED_REQUESTS {
                    self.queued.pop_front();
                }
                self.queued.push_back(SampleRequest {
                    id: msg.id,
                    batch_size: msg.batch_size as usize,
                });
            }
        }
        Ok(any)
    }

    fn receive_priority_updates(
        &mut self,
        apply: &mut dyn FnMut(&[SampleKey], &[f32]),
    ) -> anyhow::Result<usize> {
        let mut n = 0;
        while let Ok(Some(sample)) = self.updates.receive() {
            self.keys.clear();
            self.priorities.clear();
            for u in sample.payload() {
                self.keys.push(u.key);
                self.priorities.push(u.priority);
            }
            apply(&self.keys, &self.priorities);
            n += self.keys.len();
        }
        Ok(n)
    }

    fn receive_sample_request(&mut self) -> anyhow::Result<Option<SampleRequest>> {
        self.answer_control()?;
        Ok(self.queued.pop_front())
    }

    fn send_batch(
        &mut self,
        request: &SampleRequest,
        progress: ReplayProgress,
        fill: &mut dyn FnMut(&mut dyn BatchWriter) -> bool,
    ) -> anyhow::Result<()> {
        let header = self.header(request.id, STATUS_OK, progress);
        let len = request.batch_size;
        let mut sample = self
            .batches
            .loan_slice_uninit(len)
            .map_err(|e| anyhow::anyhow!("cannot loan a batch of {len}: {e:?}"))?;
        *sample.user_header_mut() = header;
        let mut writer = ShmWriter {
            items: sample.payload_mut(),
            written: 0,
        };
        let filled = fill(&mut writer) && writer.written == len;
        let result = if filled {
            // SAFETY: `fill` wrote all `len` items (checked through `written`).
            unsafe { sample.assume_init() }.send()
        } else {
            drop(sample);
            send_header_only(&self.batches, header)
                .map_err(|e| anyhow::anyhow!("cannot loan an empty batch: {e:?}"))?
        };
        self.services.learner_wake.notify();
        match result {
            Ok(_) | Err(SendError::UnableToDeliver) => Ok(()),
            Err(e) => Err(anyhow::anyhow!("cannot send a batch: {e:?}")),
        }
    }

    fn wait(&mut self, timeout: Duration, _transitions: bool) -> bool {
        // Notified after every send to us, so sleeping the whole `timeout` misses
        // nothing: a notification that came while we were busy returns at once.
        // Held-back transitions wake us too; their sender then blocks on its full
        // queue, so that costs at most `actor_queue` wake-ups.
        nap(&self.wake, timeout)
    }

    fn housekeeping(&mut self) -> anyhow::Result<()> {
        self.services.cleanup_dead_nodes();
        // Forget senders that went quiet or whose actor is gone.
        self.senders.retain(|_, state| {
            state.last_seen.elapsed() < FORGET_AFTER
                && state.service.dynamic_config().number_of_publishers() > 0
        });
        let senders = &self.senders;
        self.order.retain(|sender| senders.contains_key(sender));
        Ok(())
    }

    fn lost(&self) -> u64 {
        self.lost
    }
}

/// Writes sampled transitions straight into a loaned shared-memory slice.
struct ShmWriter<'a> {
    items: &'a mut [MaybeUninit<BatchItem>],
    written: usize,
}

impl BatchWriter for ShmWriter<'_> {
    fn reserve(&mut self, len: usize) {
        assert!(
            len <= self.items.len(),
            "batch of {len} in a slice of {}",
            self.items.len()
        );
    }

    fn write(&mut self, index: usize, item: &SampledTransition<'_>) {
        let p = self.items[index].as_mut_ptr();
        // SAFETY: `p` points at one properly aligned, writable `BatchItem`; each field
        // is written through a raw pointer without reading or creating a reference to
        // uninitialised memory.
        unsafe {
            std::ptr::copy_nonoverlapping(
                item.obs.as_ptr(),
                (&raw mut (*p).obs).cast::<u8>(),
                OBS_BYTES,
            );
            std::ptr::copy_nonoverlapping(
                item.next_obs.as_ptr(),
                (&raw mut (*p).next_obs).cast::<u8>(),
                OBS_BYTES,
            );
            (&raw mut (*p).next_mask).write(*item.next_mask);
            (&raw mut (*p).key).write(item.key);
            (&raw mut (*p).weight).write(item.weight);
            (&raw mut (*p).reward).write(item.reward);
            (&raw mut (*p).discount).write(item.discount);
            (&raw mut (*p).action).write(item.action);
        }
        self.written += 1;
    }
}
