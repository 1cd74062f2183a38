//! How actors, the learner and the replay service talk: traits for each end, with an
//! in-process implementation (crossbeam channels, single-process mode) and an iceoryx2
//! one (processes, zero-copy shared memory). [`crate::ReplayService`] runs the same code
//! over either.

pub mod in_process;
pub mod ipc;

use std::time::Duration;

use crate::prioritized_replay::BatchWriter;
use crate::{Batch, ReplayProgress, SampleKey, Transition};

/// Actor end: delivers transitions to the replay.
pub trait TransitionSink: Send {
    /// Delivers `transitions` in order, waiting while the replay holds inserts back
    /// (rate limiter). Errors only when the replay is gone.
    fn send(&mut self, transitions: &[Transition]) -> anyhow::Result<()>;
}

/// Learner end: asks for batches and sends back priorities.
pub trait LearnerReplayClient: Send {
    /// Asks for a batch of `batch_size` and waits up to `timeout` for it, reusing
    /// `out`'s buffers. Returns false on timeout (the replay is below its minimum size
    /// or the rate limiter holds sampling back); the request stays pending and the next
    /// call collects it.
    fn sample_into(
        &mut self,
        batch_size: usize,
        timeout: Duration,
        out: &mut Batch,
    ) -> anyhow::Result<bool>;

    /// [`Self::sample_into`] a new batch; `None` on timeout.
    fn sample(&mut self, batch_size: usize, timeout: Duration) -> anyhow::Result<Option<Batch>> {
        let mut batch = Batch::default();
        Ok(self
            .sample_into(batch_size, timeout, &mut batch)?
            .then_some(batch))
    }

    /// Sends new priorities (|TD error|) for sampled keys; keys of evicted transitions
    /// are ignored by the replay.
    fn update_priorities(&mut self, keys: &[SampleKey], priorities: &[f32]) -> anyhow::Result<()>;
}

/// A learner's request for one batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SampleRequest {
    /// Echoed in the answer, so a late answer to an older request is recognised.
    pub id: u64,
    /// Transitions wanted.
    pub batch_size: usize,
}

/// Service end, polled by [`crate::ReplayService::run`].
pub trait ServerTransport {
    /// Hands at most one waiting chunk of transitions to `insert`; returns its length
    /// (0 when nothing waits).
    fn receive_transitions(
        &mut self,
        insert: &mut dyn FnMut(&[Transition]),
    ) -> anyhow::Result<usize>;

    /// Hands every waiting priority update to `apply`; returns the number of keys.
    fn receive_priority_updates(
        &mut self,
        apply: &mut dyn FnMut(&[SampleKey], &[f32]),
    ) -> anyhow::Result<usize>;

    /// The oldest waiting sample request, if any.
    fn receive_sample_request(&mut self) -> anyhow::Result<Option<SampleRequest>>;

    /// Answers `request`: `fill` gathers the batch into the writer it is given (in
    /// place in shared memory for iceoryx2) and returns false when nothing was written.
    fn send_batch(
        &mut self,
        request: &SampleRequest,
        progress: ReplayProgress,
        fill: &mut dyn FnMut(&mut dyn BatchWriter) -> bool,
    ) -> anyhow::Result<()>;

    /// Answers control messages (hellos, flushes, pings) that must never wait for the
    /// rate limiter; returns whether there were any.
    fn answer_control(&mut self) -> anyhow::Result<bool> {
        Ok(false)
    }

    /// Waits up to `timeout` for something to arrive (transitions only when
    /// `transitions` is true: the rate limiter may be holding them back); may return
    /// early. Returns whether something arrived (false: the timeout ended it).
    fn wait(&mut self, timeout: Duration, transitions: bool) -> bool;

    /// Periodic upkeep (e.g. cleaning up killed peers); called about every
    /// `service.dead_node_check_ms`.
    fn housekeeping(&mut self) -> anyhow::Result<()> {
        Ok(())
    }

    /// Transitions that peers sent but that never arrived, so far.
    fn lost(&self) -> u64 {
        0
    }
}
