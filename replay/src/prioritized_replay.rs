//! The in-process prioritized replay: a FIFO ring of transitions, proportional
//! prioritization through a sum/min/max tree, importance-sampling weights with annealed
//! beta, and priority updates keyed by (slot, generation).

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::ReplayParams;
use crate::cow_chunks::CowChunks;
use crate::frame_store::{Frame, FrameStore};
use crate::priority_tree::PriorityTree;
use crate::slot::Slot;
use crate::transition::TransitionError;
use crate::{Batch, SampleKey, Transition, WorkspaceMask};
use unload_types::MAX_PRIORITY;

/// Distinct actor ids whose refusals [`PrioritizedReplay::take_rejections`] reports
/// between two calls; refusals from further ids are only counted in
/// [`Counters::rejected`] (a sender with garbage ids cannot grow the map without bound).
pub const MAX_REJECTING_ACTORS: usize = 256;

/// One sampled transition, borrowed from the replay while a batch is gathered.
#[derive(Clone, Copy, Debug)]
pub struct SampledTransition<'a> {
    /// Key for a later priority update.
    pub key: SampleKey,
    /// Max-normalised importance-sampling weight.
    pub weight: f32,
    /// Observation s.
    pub obs: &'a Frame,
    /// Observation s'.
    pub next_obs: &'a Frame,
    /// Workspace mask of s'.
    pub next_mask: &'a WorkspaceMask,
    /// Action pixel index.
    pub action: u16,
    /// Reward.
    pub reward: f32,
    /// Discount.
    pub discount: f32,
}

/// Destination of a gathered batch: [`Batch`] in memory, or an iceoryx2 payload.
pub trait BatchWriter {
    /// Makes room for `len` transitions (called once, before the writes).
    fn reserve(&mut self, len: usize);
    /// Writes the `index`-th sampled transition.
    fn write(&mut self, index: usize, item: &SampledTransition<'_>);
}

impl BatchWriter for Batch {
    fn reserve(&mut self, len: usize) {
        // Reuses the buffers' capacity: no allocation or page faults after the first batch.
        self.obs.resize(len * Batch::OBS_STRIDE, 0);
        self.next_obs.resize(len * Batch::OBS_STRIDE, 0);
        self.next_mask.resize(len * Batch::MASK_STRIDE, 0);
        self.actions.resize(len, 0);
        self.rewards.resize(len, 0.0);
        self.discounts.resize(len, 0.0);
        self.weights.resize(len, 0.0);
        self.keys.resize(
            len,
            SampleKey {
                slot: 0,
                generation: 0,
            },
        );
    }

    fn write(&mut self, i: usize, item: &SampledTransition<'_>) {
        let (o, m) = (Batch::OBS_STRIDE, Batch::MASK_STRIDE);
        self.obs[i * o..(i + 1) * o].copy_from_slice(item.obs);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(item.next_obs);
        self.next_mask[i * m..(i + 1) * m].copy_from_slice(&item.next_mask.0);
        self.actions[i] = item.action;
        self.rewards[i] = item.reward;
        self.discounts[i] = item.discount;
        self.weights[i] = item.weight;
        self.keys[i] = item.key;
    }
}

/// Ape-X's prioritized replay. Cloning is cheap (copy-on-write chunks) and gives an
/// independent replay: that is how a snapshot is written without stalling inserts.
#[derive(Clone, Debug)]
pub struct PrioritizedReplay {
    pub(crate) params: ReplayParams,
    pub(crate) tree: PriorityTree,
    pub(crate) slots: CowChunks<Slot>,
    pub(crate) frames: FrameStore,
    /// Per actor, the frame of its last s' (one reference held), to store s once.
    pub(crate) last_next_obs: BTreeMap<u32, u32>,
    pub(crate) cursor: usize,
    pub(crate) counters: Counters,
    pub(crate) rng: ChaCha8Rng,
    /// Refusals of [`Self::insert_all`] not yet taken, by actor id.
    pub(crate) rejections: BTreeMap<u32, Rejected>,
    /// Per actor, the episode whose end was counted last: an n-step actor ends an
    /// episode with up to n transitions of discount 0, and it counts once. Not in
    /// snapshots (a restore may count an episode cut by the snapshot twice).
    pub(crate) episode_ends: BTreeMap<u32, u64>,
}

/// Transitions with one actor id that [`PrioritizedReplay::insert_all`] refused since
/// the last [`PrioritizedReplay::take_rejections`].
#[derive(Clone, Debug, PartialEq)]
pub struct Rejected {
    /// The actor id the transitions carried.
    pub actor_id: u32,
    /// How many were refused.
    pub count: u64,
    /// Why the first of them was.
    pub first: TransitionError,
}

/// Lifetime counters of a replay (kept across snapshots, but for `rejected`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Transitions inserted (also the next generation).
    pub inserts: u64,
    /// Batches sampled.
    pub batches: u64,
    /// Transitions sampled.
    pub sampled: u64,
    /// Priority updates applied.
    pub updates: u64,
    /// Priority updates ignored because their transition was evicted.
    pub stale_updates: u64,
    /// Transitions evicted.
    pub evictions: u64,
    /// Episodes ended (a transition with discount 0 of an (actor, episode) not ended
    /// before): episodes of all actors.
    pub episodes: u64,
    /// Transitions refused by [`PrioritizedReplay::insert_all`] (failed
    /// [`Transition::check`]). Counted since this process started: snapshots do not
    /// keep it.
    pub rejected: u64,
}

impl PrioritizedReplay {
    /// An empty replay. `params` should have passed [`ReplayParams::validate`].
    pub fn new(params: ReplayParams) -> Self {
        Self {
            tree: PriorityTree::new(params.capacity),
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            params,
            slots: CowChunks::new(),
            frames: FrameStore::default(),
            last_next_obs: BTreeMap::new(),
            cursor: 0,
            counters: Counters::default(),
            rejections: BTreeMap::new(),
            episode_ends: BTreeMap::new(),
        }
    }

    /// Parameters it was built with.
    pub fn params(&self) -> &ReplayParams {
        &self.params
    }

    /// Transitions stored.
    pub fn len(&self) -> usize {
        self.slots.len()
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.slots.is_empty()
    }

    /// Lifetime counters.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// Bytes held by the stored data (frames, slots, trees).
    pub fn bytes_in_memory(&self) -> usize {
        self.frames.allocated() * (size_of::<Frame>() + 4)
            + self.slots.len() * size_of::<Slot>()
            + self.params.capacity.next_power_of_two() * 2 * 3 * 8
    }

    /// Frames stored (each s and s' once): about `len() + actors` when actors send
    /// consecutive decisions, `2 * len()` at worst.
    pub fn frames_live(&self) -> usize {
        self.frames.live()
    }

    /// Current importance-sampling exponent.
    pub fn beta(&self) -> f64 {
        let p = &self.params;
        let progress = if p.beta_anneal_batches == 0 {
            1.0
        } else {
            (self.counters.batches as f64 / p.beta_anneal_batches as f64).min(1.0)
        };
        p.beta_start + (p.beta_end - p.beta_start) * progress
    }

    /// Largest raw priority stored (1 when empty): what a transition without an
    /// initial priority gets.
    pub fn max_priority(&self) -> f64 {
        if self.is_empty() {
            1.0
        } else {
            self.tree.max_raw()
        }
    }

    /// Stores `t`, evicting the oldest transition when full. Its priority is
    /// `t.priority` when > 0, else (NaN or 0) [`Self::max_priority`].
    ///
    /// # Panics
    /// When `t` fails [`Transition::check`]. For what actors send, use
    /// [`Self::insert_all`] or [`Self::try_insert`].
    pub fn insert(&mut self, t: &Transition) -> SampleKey {
        self.try_insert(t).unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`Self::insert`], or the reason `t` was refused (nothing is stored then).
    pub fn try_insert(&mut self, t: &Transition) -> Result<SampleKey, TransitionError> {
        t.check()?;
        let priority = if t.priority.is_finite() && t.priority > 0.0 {
            f64::from(t.priority)
        } else {
            self.max_priority()
        };
        let obs = match self.last_next_obs.get(&t.actor_id) {
            Some(&f) if self.frames.get(f) == &t.obs => {
                self.frames.retain(f);
                f
            }
            _ => self.frames.insert(&t.obs),
        };
        let next_obs = self.frames.insert(&t.next_obs);
        self.frames.retain(next_obs);
        if let Some(old) = self.last_next_obs.insert(t.actor_id, next_obs) {
            self.frames.release(old);
        }
        let slot = Slot {
            obs,
            next_obs,
            generation: self.counters.inserts,
            next_mask: t.next_mask,
            reward: t.reward,
            discount: t.discount,
            action: t.action,
            step: t.step,
            actor_id: t.actor_id,
            episode_id: t.episode_id,
            weight_version: t.weight_version,
        };
        let index = self.cursor;
        if index < self.slots.len() {
            let old = std::mem::replace(self.slots.get_mut(index), slot);
            self.frames.release(old.obs);
            self.frames.release(old.next_obs);
            self.counters.evictions += 1;
        } else {
            self.slots.push(slot);
        }
        self.set_priority(index, priority);
        self.cursor = (index + 1) % self.params.capacity;
        self.counters.inserts += 1;
        if t.discount == 0.0
            && self.episode_ends.insert(t.actor_id, t.episode_id) != Some(t.episode_id)
        {
            self.counters.episodes += 1;
        }
        Ok(SampleKey {
            slot: index as u32,
            generation: slot.generation,
        })
    }

    /// Stores each transition in order, skipping those that fail [`Transition::check`]:
    /// they are counted in [`Counters::rejected`] and reported, per actor id, by
    /// [`Self::take_rejections`].
    pub fn insert_all(&mut self, transitions: &[Transition]) {
        for t in transitions {
            if let Err(error) = self.try_insert(t) {
                self.counters.rejected += 1;
                let room = self.rejections.len() < MAX_REJECTING_ACTORS;
                match self.rejections.get_mut(&error.actor_id) {
                    Some(r) => r.count += 1,
                    None if room => {
                        self.rejections.insert(
                            error.actor_id,
                            Rejected {
                                actor_id: error.actor_id,
                                count: 1,
                                first: error,
                            },
                        );
                    }
                    None => {}
                }
            }
        }
    }

    /// The refusals of [`Self::insert_all`] since the last call, one per actor id
    /// (ascending), and forgets them. The service logs each (naming the actor and the
    /// first reason) and adds its count to its metrics.
    pub fn take_rejections(&mut self) -> Vec<Rejected> {
        std::mem::take(&mut self.rejections).into_values().collect()
    }

    fn set_priority(&mut self, index: usize, priority: f64) {
        let raw = priority.max(self.params.priority_epsilon);
        self.tree.set(index, raw.powf(self.params.alpha), raw);
    }

    /// Whether `key` still names the transition it was sampled as.
    pub fn is_current(&self, key: SampleKey) -> bool {
        let slot = key.slot as usize;
        slot < self.slots.len() && self.slots.get(slot).generation == key.generation
    }

    /// Sets the priorities of the keyed transitions; keys of evicted transitions and
    /// priorities outside [0, [`MAX_PRIORITY`]] (NaN, negative, a learner's 3.4e38) are
    /// skipped. Returns how many were applied.
    pub fn update_priorities(&mut self, keys: &[SampleKey], priorities: &[f32]) -> usize {
        let mut applied = 0;
        for (&key, &p) in keys.iter().zip(priorities) {
            if !self.is_current(key) {
                self.counters.stale_updates += 1;
            } else if (0.0..=MAX_PRIORITY).contains(&p) {
                self.set_priority(key.slot as usize, f64::from(p));
                applied += 1;
            }
        }
        self.counters.updates += applied as u64;
        applied
    }

    /// Draws `len` transitions with P(i) = p_i^alpha / sum p^alpha (stratified: one
    /// draw per equal slice of the total), and hands each, with its weight
    /// w_i = (N P(i))^-beta / max_j w_j, to `out`. Returns false (writes nothing)
    /// when the replay is empty.
    pub fn sample_into(&mut self, len: usize, out: &mut dyn BatchWriter) -> bool {
        if self.is_empty() || len == 0 {
            return false;
        }
        let beta = self.beta();
        let total = self.tree.total();
        let min = self.tree.min();
        let segment = total / len as f64;
        out.reserve(len);
        for i in 0..len {
            let mass = ((i as f64 + self.rng.random::<f64>()) * segment).min(total);
            let index = self.tree.find(mass);
            let slot = self.slots.get(index);
            // (N P(i))^-beta / (N P_min)^-beta = (p_i / p_min)^-beta.
            let weight = (self.tree.value(index) / min).powf(-beta) as f32;
            out.write(
                i,
                &SampledTransition {
                    key: SampleKey {
                        slot: index as u32,
                        generation: slot.generation,
                    },
                    weight,
                    obs: self.frames.get(slot.obs),
                    next_obs: self.frames.get(slot.next_obs),
                    next_mask: &slot.next_mask,
                    action: slot.action,
                    reward: slot.reward,
                    discount: slot.discount,
                },
            );
        }
        self.counters.batches += 1;
        self.counters.sampled += len as u64;
        true
    }

    /// [`Self::sample_into`] a new [`Batch`]; `None` when empty.
    pub fn sample(&mut self, len: usize) -> Option<Batch> {
        let mut batch = Batch::default();
        self.sample_into(len, &mut batch).then_some(batch)
    }

    /// Keys of all stored transitions, oldest first.
    pub fn keys(&self) -> impl Iterator<Item = SampleKey> + '_ {
        let n = self.slots.len();
        let start = if n < self.params.capacity {
            0
        } else {
            self.cursor
        };
        (0..n).map(move |k| {
            let slot = (start + k) % n;
            SampleKey {
                slot: slot as u32,
                generation: self.slots.get(slot).generation,
            }
        })
    }

    /// The stored transition `key` names (with its current raw priority), if current.
    pub fn get(&self, key: SampleKey) -> Option<Transition> {
        if !self.is_current(key) {
            return None;
        }
        let s = self.slots.get(key.slot as usize);
        Some(Transition {
            obs: *self.frames.get(s.obs),
            next_obs: *self.frames.get(s.next_obs),
            next_mask: s.next_mask,
            reward: s.reward,
            discount: s.discount,
            priority: self.tree.raw(key.slot as usize) as f32,
            action: s.action,
            step: s.step,
            actor_id: s.actor_id,
            episode_id: s.episode_id,
            weight_version: s.weight_version,
        })
    }

    /// Sampling probability P(i) of a current key.
    pub fn probability(&self, key: SampleKey) -> Option<f64> {
        self.is_current(key)
            .then(|| self.tree.value(key.slot as usize) / self.tree.total())
    }

    /// Sum of p^alpha over the stored transitions, as the tree holds it.
    pub fn total_priority(&self) -> f64 {
        self.tree.total()
    }
}
