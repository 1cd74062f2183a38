//! The replay service: owns a [`PrioritizedReplay`] and a [`RateLimiter`], and serves
//! actors and a learner over any [`ServerTransport`] with the same loop.

use std::path::PathBuf;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::ReplayProgress;
use crate::config::{ReplayConfig, ServiceConfig};
use crate::metrics::ReplayMetrics;
use crate::prioritized_replay::{Counters, PrioritizedReplay};
use crate::rate_limiter::RateLimiter;
use crate::shutdown::Shutdown;
use crate::snapshot::SnapshotError;
use crate::transport::{SampleRequest, ServerTransport};

/// The longest the loop sleeps between turns: a stop requested by another thread (which
/// wakes nothing) is seen within this, and so is a peer that never notifies.
const LONGEST_SLEEP: Duration = Duration::from_millis(100);
/// Chunks of transitions taken per loop turn before requests are looked at again.
const CHUNKS_PER_TURN: usize = 64;

/// Owns the replay; see [`ReplayService::run`].
pub struct ReplayService {
    replay: PrioritizedReplay,
    limiter: RateLimiter,
    metrics: ReplayMetrics,
    config: ServiceConfig,
    /// Counters as last reported to the metrics.
    reported: Counters,
    reported_lost: u64,
}

impl ReplayService {
    /// A service with an empty replay.
    pub fn new(config: &ReplayConfig) -> Self {
        Self::from_replay(PrioritizedReplay::new(config.replay.clone()), config)
    }

    /// A service around `replay` (e.g. restored from a snapshot); the rate limiter
    /// resumes from its lifetime counters.
    pub fn from_replay(replay: PrioritizedReplay, config: &ReplayConfig) -> Self {
        let c = replay.counters();
        Self {
            limiter: RateLimiter::new(config.rate_limiter.clone())
                .with_counts(c.inserts, c.sampled),
            replay,
            metrics: ReplayMetrics::unregistered().expect("metric names are valid"),
            config: config.service.clone(),
            reported: Counters::default(),
            reported_lost: 0,
        }
    }

    /// Loads `service.snapshot_path` when the file exists, else starts empty.
    /// A bad snapshot is an error (never silently dropped data).
    pub fn restore_or_new(config: &ReplayConfig) -> Result<Self, SnapshotError> {
        let path = &config.service.snapshot_path;
        if path.as_os_str().is_empty() || !path.exists() {
            return Ok(Self::new(config));
        }
        let replay = PrioritizedReplay::read_snapshot(path, &config.replay)?;
        Ok(Self::from_replay(replay, config))
    }

    /// Reports into `metrics` (e.g. registered in the default registry).
    pub fn with_metrics(mut self, metrics: ReplayMetrics) -> Self {
        self.metrics = metrics;
        self
    }

    /// The replay as it is now.
    pub fn replay(&self) -> &PrioritizedReplay {
        &self.replay
    }

    /// Serves until `shutdown` is set, then writes a final snapshot (when a path is
    /// configured) and returns the replay. An error of the transport stops serving
    /// but still keeps what was received: the snapshot is written before it is
    /// returned.
    ///
    /// Each turn: answer control messages (hellos, flushes, pings: never held back);
    /// apply waiting priority updates; answer the pending sample request if the rate
    /// limiter allows (else keep it: the learner waits); take transitions while the
    /// limiter allows (else leave them queued: the actors wait); every
    /// `dead_node_check_ms` do transport upkeep and refresh the metrics; every
    /// `snapshot_period_s` start a background snapshot from a cheap clone. With
    /// nothing to do it sleeps until the transport wakes it or upkeep is due.
    pub fn run(
        mut self,
        transport: &mut dyn ServerTransport,
        shutdown: &Shutdown,
    ) -> anyhow::Result<PrioritizedReplay> {
        let mut writer = None;
        let served = self.serve(transport, shutdown, &mut writer);
        if let Some(w) = writer.take() {
            let _ = w.join();
        }
        let saved = self.finish(transport);
        served?;
        saved?;
        Ok(self.replay)
    }

    fn serve(
        &mut self,
        transport: &mut dyn ServerTransport,
        shutdown: &Shutdown,
        writer: &mut Option<JoinHandle<()>>,
    ) -> anyhow::Result<()> {
        let upkeep = Duration::from_millis(self.config.dead_node_check_ms.max(1));
        let period = Duration::from_secs(self.config.snapshot_period_s);
        let mut pending: Option<SampleRequest> = None;
        let (mut sample_waiting, mut insert_waiting) = (false, false);
        let mut last_upkeep = Instant::now();
        let mut last_snapshot = Instant::now();
        while !shutdown.requested() {
            let mut busy = transport.answer_control()?;
            let replay = &mut self.replay;
            busy |= transport.receive_priority_updates(&mut |keys, priorities| {
                replay.update_priorities(keys, priorities);
            })? > 0;

            if pending.is_none() {
                pending = transport.receive_sample_request()?;
            }
            if let Some(request) = pending {
                let n = request.batch_size;
                if n > self.config.max_batch {
                    // Cannot be answered; an empty batch tells the learner so.
                    transport.send_batch(&request, self.progress(), &mut |_| false)?;
                    pending = None;
                } else if self.limiter.can_sample(n, self.replay.len()) {
                    let progress = self.progress();
                    let replay = &mut self.replay;
                    transport.send_batch(&request, progress, &mut |writer| {
                        replay.sample_into(n, writer)
                    })?;
                    self.limiter.on_sample(n);
                    pending = None;
                    sample_waiting = false;
                    busy = true;
                } else if !sample_waiting {
                    sample_waiting = true;
                    self.metrics
                        .rate_limiter_waits
                        .with_label_values(&["sample"])
                        .inc();
                }
            }

            for _ in 0..CHUNKS_PER_TURN {
                if !self.limiter.can_insert(self.replay.len()) {
                    if !insert_waiting {
                        insert_waiting = true;
                        self.metrics
                            .rate_limiter_waits
                            .with_label_values(&["insert"])
                            .inc();
                    }
                    break;
                }
                insert_waiting = false;
                let Some(stored) = self.receive_chunk(transport)? else {
                    break;
                };
                self.limiter.on_insert(stored);
                busy = true;
            }

            if last_upkeep.elapsed() >= upkeep {
                last_upkeep = Instant::now();
                transport.housekeeping()?;
                self.report(transport.lost());
            }
            if !period.is_zero()
                && last_snapshot.elapsed() >= period
                && writer.as_ref().is_none_or(|w| w.is_finished())
            {
                last_snapshot = Instant::now();
                if let Some(w) = writer.take() {
                    let _ = w.join();
                }
                *writer = self.spawn_snapshot()?;
            }
            if !busy {
                // Woken by whatever arrives; else sleeps until the next upkeep.
                let until_upkeep = upkeep.saturating_sub(last_upkeep.elapsed());
                let woken = transport.wait(
                    until_upkeep.min(LONGEST_SLEEP),
                    self.limiter.can_insert(self.replay.len()),
                );
                let ended_by = if woken { "wake" } else { "timeout" };
                self.metrics.sleeps.with_label_values(&[ended_by]).inc();
            }
        }
        Ok(())
    }

    /// Takes one waiting chunk into the replay; returns how many transitions were
    /// stored (bad ones are refused: see [`PrioritizedReplay::insert_all`]), `None`
    /// when nothing was waiting.
    fn receive_chunk(
        &mut self,
        transport: &mut dyn ServerTransport,
    ) -> anyhow::Result<Option<usize>> {
        let before = self.replay.counters().inserts;
        let replay = &mut self.replay;
        let mut actor = None;
        let received = transport.receive_transitions(&mut |chunk| {
            actor = chunk.first().map(|t| t.actor_id);
            replay.insert_all(chunk)
        })?;
        let stored = (self.replay.counters().inserts - before) as usize;
        if let Some(actor) = actor {
            self.metrics
                .actor_inserts
                .with_label_values(&[actor.to_string().as_str()])
                .inc_by(stored as u64);
        }
        Ok((received > 0).then_some(stored))
    }

    /// Keeps what actors had already queued (whatever the rate limiter says), then
    /// writes the final snapshot.
    fn finish(&mut self, transport: &mut dyn ServerTransport) -> anyhow::Result<()> {
        for _ in 0..self.config.max_actors * self.config.actor_queue {
            match self.receive_chunk(transport) {
                Ok(None) | Err(_) => break,
                Ok(Some(_)) => {}
            }
        }
        self.report(transport.lost());
        if let Some(path) = self.snapshot_path() {
            let start = Instant::now();
            self.replay.write_snapshot(&path)?;
            self.metrics
                .snapshot_seconds
                .observe(start.elapsed().as_secs_f64());
        }
        Ok(())
    }

    /// The system's progress as this replay counts it.
    pub fn progress(&self) -> ReplayProgress {
        let c = self.replay.counters();
        ReplayProgress {
            inserts: c.inserts,
            episodes: c.episodes,
        }
    }

    fn snapshot_path(&self) -> Option<PathBuf> {
        let path = &self.config.snapshot_path;
        (!path.as_os_str().is_empty()).then(|| path.clone())
    }

    /// Writes a clone of the replay from a thread (inserts go on meanwhile; a chunk
    /// they touch is copied once while the writer still shares it).
    fn spawn_snapshot(&self) -> anyhow::Result<Option<JoinHandle<()>>> {
        let Some(path) = self.snapshot_path() else {
            return Ok(None);
        };
        let copy = self.replay.clone();
        let seconds = self.metrics.snapshot_seconds.clone();
        let handle = std::thread::Builder::new()
            .name("replay-snapshot".into())
            .spawn(move || {
                let start = Instant::now();
                match copy.write_snapshot(&path) {
                    Ok(_) => seconds.observe(start.elapsed().as_secs_f64()),
                    // The previous snapshot stays in place; the next period tries again.
                    Err(e) => eprintln!("warning: periodic replay snapshot failed: {e}"),
                }
            })?;
        Ok(Some(handle))
    }

    fn report(&mut self, lost: u64) {
        for rejected in self.replay.take_rejections() {
            eprintln!(
                "warning: replay refused {} transition(s) from actor {}; first: {}",
                rejected.count, rejected.actor_id, rejected.first
            );
            self.metrics.count_rejected(&rejected);
        }
        let (reported, reported_lost) = (&mut self.reported, &mut self.reported_lost);
        let c = self.replay.counters();
        let m = &self.metrics;
        m.inserts.inc_by(c.inserts - reported.inserts);
        m.sampled.inc_by(c.sampled - reported.sampled);
        m.batches.inc_by(c.batches - reported.batches);
        m.priority_updates.inc_by(c.updates - reported.updates);
        m.evictions.inc_by(c.evictions - reported.evictions);
        m.lost.inc_by(lost - *reported_lost);
        m.size.set(self.replay.len() as i64);
        m.bytes.set(self.replay.bytes_in_memory() as i64);
        *reported = c;
        *reported_lost = lost;
    }
}
