//! In-process transport over crossbeam channels, for the single-process mode: actor
//! and learner threads talk to a [`crate::ReplayService`] thread. Batches travel with
//! their buffers, which the learner hands back with its next request, so steady-state
//! sampling allocates nothing.

use std::time::{Duration, Instant};

use anyhow::Context;
use crossbeam_channel::{Receiver, Select, Sender, TryRecvError, bounded, unbounded};

use super::{LearnerReplayClient, ReplayProgress, SampleRequest, ServerTransport, TransitionSink};
use crate::prioritized_replay::BatchWriter;
use crate::{Batch, SampleKey, Transition};

/// A chunk of transitions from an actor.
type Chunk = Vec<Transition>;
/// A request with the buffer to fill.
type Request = (SampleRequest, Batch);
/// Keys and their new priorities.
type Update = (Vec<SampleKey>, Vec<f32>);
/// Request id, batch, and whether it was filled.
type Answer = (u64, Batch, bool);

/// Creates a connected pair: the service's end, and a factory of actor and learner ends.
/// `queue` bounds the chunks of transitions in flight (actors block beyond it).
pub fn channel(queue: usize) -> (InProcessServer, InProcessConnector) {
    let (transitions_tx, transitions_rx) = bounded(queue.max(1));
    let (requests_tx, requests_rx) = unbounded();
    let (updates_tx, updates_rx) = unbounded();
    let (batches_tx, batches_rx) = unbounded();
    let keepalive = (
        transitions_tx.clone(),
        requests_tx.clone(),
        updates_tx.clone(),
    );
    let server = InProcessServer {
        transitions: transitions_rx,
        requests: requests_rx,
        updates: updates_rx,
        batches: batches_tx,
        buffer: None,
        _keepalive: keepalive,
    };
    let connector = InProcessConnector {
        transitions: transitions_tx,
        requests: requests_tx,
        updates: updates_tx,
        batches: Some(batches_rx),
    };
    (server, connector)
}

/// Makes actor sinks (any number) and the learner client (one).
pub struct InProcessConnector {
    transitions: Sender<Chunk>,
    requests: Sender<Request>,
    updates: Sender<Update>,
    batches: Option<Receiver<Answer>>,
}

impl InProcessConnector {
    /// A new actor end.
    pub fn sink(&self) -> InProcessSink {
        InProcessSink {
            transitions: self.transitions.clone(),
        }
    }

    /// The learner end; `None` after the first call (one learner per replay).
    pub fn learner(&mut self) -> Option<InProcessLearner> {
        let batches = self.batches.take()?;
        Some(InProcessLearner {
            requests: self.requests.clone(),
            updates: self.updates.clone(),
            batches,
            next_id: 0,
            pending: None,
        })
    }
}

/// Actor end of the in-process transport.
pub struct InProcessSink {
    transitions: Sender<Chunk>,
}

impl TransitionSink for InProcessSink {
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()> {
        self.transitions.send(transitions.to_vec()).map_err(|_| {
            anyhow::anyhow!("the replay service has stopped; no transition can be delivered")
        })
    }
}

/// Learner end of the in-process transport.
pub struct InProcessLearner {
    requests: Sender<Request>,
    updates: Sender<Update>,
    batches: Receiver<Answer>,
    next_id: u64,
    pending: Option<SampleRequest>,
}

impl LearnerReplayClient for InProcessLearner {
    fn sample_into(
        &mut self,
        batch_size: usize,
        timeout: Duration,
        out: &mut Batch,
    ) -> anyhow::Result<bool> {
        let gone = || anyhow::anyhow!("the replay service has stopped");
        if self.pending.is_none() {
            let request = SampleRequest {
                id: self.next_id,
                batch_size,
            };
            self.next_id += 1;
            self.requests
                .send((request, std::mem::take(out)))
                .map_err(|_| gone())?;
            self.pending = Some(request);
        }
        let deadline = Instant::now() + timeout;
        loop {
            let (id, batch, filled) = match self.batches.recv_deadline(deadline) {
                Ok(answer) => answer,
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => return Ok(false),
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => return Err(gone()),
            };
            let pending = self.pending.context("answer without a request")?;
            if id != pending.id {
                continue;
            }
            self.pending = None;
            *out = batch;
            if filled && pending.batch_size == batch_size {
                return Ok(true);
            }
            // An older request of another size, or an empty answer: ask again.
            return self.sample_into(
                batch_size,
                deadline.saturating_duration_since(Instant::now()),
                out,
            );
        }
    }

    fn update_priorities(&mut self, keys: &[SampleKey], priorities: &[f32]) -> anyhow::Result<()> {
        anyhow::ensure!(
            keys.len() == priorities.len(),
            "{} keys but {} priorities",
            keys.len(),
            priorities.len()
        );
        self.updates
            .send((keys.to_vec(), priorities.to_vec()))
            .map_err(|_| anyhow::anyhow!("the replay service has stopped"))
    }
}

/// Service end of the in-process transport.
pub struct InProcessServer {
    transitions: Receiver<Chunk>,
    requests: Receiver<Request>,
    updates: Receiver<Update>,
    batches: Sender<Answer>,
    /// The buffer that came with the request being answered.
    buffer: Option<Batch>,
    /// Own senders, so that the receivers never disconnect (a disconnected channel is
    /// always "ready" and would turn [`ServerTransport::wait`] into a spin).
    _keepalive: (Sender<Chunk>, Sender<Request>, Sender<Update>),
}

impl ServerTransport for InProcessServer {
    fn receive_transitions(
        &mut self,
        insert: &mut dyn FnMut(&[Transition]),
    ) -> anyhow::Result<usize> {
        match self.transitions.try_recv() {
            Ok(chunk) => {
                insert(&chunk);
                Ok(chunk.len())
            }
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => Ok(0),
        }
    }

    fn receive_priority_updates(
        &mut self,
        apply: &mut dyn FnMut(&[SampleKey], &[f32]),
    ) -> anyhow::Result<usize> {
        let mut n = 0;
        while let Ok((keys, priorities)) = self.updates.try_recv() {
            apply(&keys, &priorities);
            n += keys.len();
        }
        Ok(n)
    }

    fn receive_sample_request(&mut self) -> anyhow::Result<Option<SampleRequest>> {
        Ok(self.requests.try_recv().ok().map(|(request, buffer)| {
            self.buffer = Some(buffer);
            request
        }))
    }

    fn send_batch(
        &mut self,
        request: &SampleRequest,
        progress: ReplayProgress,
        fill: &mut dyn FnMut(&mut dyn BatchWriter) -> bool,
    ) -> anyhow::Result<()> {
        let mut batch = self.buffer.take().unwrap_or_default();
        let filled = fill(&mut batch);
        batch.progress = progress;
        // A learner that went away is not the service's failure.
        let _ = self.batches.send((request.id, batch, filled));
        Ok(())
    }

    fn wait(&mut self, timeout: Duration, transitions: bool) -> bool {
        let mut select = Select::new();
        if transitions {
            select.recv(&self.transitions);
        }
        select.recv(&self.requests);
        select.recv(&self.updates);
        select.ready_timeout(timeout).is_ok()
    }
}
