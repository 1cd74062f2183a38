//! The actors' policy: a copy of the target critics for batch-1 inference, the paper's
//! exploration policy, greedy masked evaluation, and Ape-X initial priorities.

use anyhow::{bail, ensure};
use rand::Rng;
use tch::{Device, Kind, Tensor};
use unload_sim::env::{ReachCheck, Reached};
use unload_sim::policy::HeuristicPolicy;
use unload_sim::{Action, Observation};
use unload_types::transition::{NUM_ACTIONS, OBS_BYTES};
use unload_types::{Transition, WorkspaceMask};

use unload_networks::device::to_vec;
use unload_networks::losses::{self, Loss};
use unload_networks::{
    Architecture, EncodedWeights, LearnerConfig, NetworkConfig, PolicyWeights, Runtime,
};

/// Acts with min_k Qbar_k(s, .) from the last weights it was given. Q-values of the
/// last n + 1 images are cached (n = `n_step`), so acting in s, then computing the
/// priority of the transition that ends in s' (from s, or n - 1 steps back), then acting
/// in s' costs one forward pass per step while the weights stay the same (new weights
/// clear the cache).
pub struct ActorPolicy {
    arch: Architecture,
    runtime: Runtime,
    /// Parameters in the compute kind, on the device.
    params: Vec<Tensor>,
    /// A second set like `params` that encoded weights are written into, then swapped
    /// in: a payload refused halfway leaves `params` as they were.
    spare: Vec<Tensor>,
    version: u64,
    epsilon: f64,
    softmax_temperature: f64,
    /// [`LearnerConfig::heuristic_prior`].
    heuristic_prior: f32,
    mask: bool,
    mask_bias: f32,
    /// [`LearnerConfig::uses_masked_target`].
    masked_target: bool,
    /// The learner's TD target and priority rule, for the initial priorities.
    loss: Box<dyn Loss>,
    /// Q maps per image: one 4096-pixel map per approach.
    maps: usize,
    cache: Vec<(Box<[u8]>, Vec<f32>)>,
    cache_states: usize,
    error: Option<anyhow::Error>,
}

impl ActorPolicy {
    /// A policy with `config`'s exploration, mask and device settings and `weights`.
    pub fn new(config: &LearnerConfig, weights: &PolicyWeights) -> anyhow::Result<Self> {
        config.validate()?;
        let mut policy = Self {
            arch: Architecture::new(config.network),
            runtime: Runtime::new(config)?,
            params: Vec::new(),
            spare: Vec::new(),
            version: 0,
            epsilon: config.epsilon,
            softmax_temperature: config.softmax_temperature,
            heuristic_prior: config.heuristic_prior,
            mask: config.mask,
            mask_bias: config.mask_bias,
            masked_target: config.uses_masked_target(),
            loss: losses::of(config),
            maps: config.network.q_maps,
            cache: Vec::new(),
            cache_states: config.n_step + 1,
            error: None,
        };
        policy.set_weights(weights)?;
        Ok(policy)
    }

    /// Replaces the weights (same network shape required; NaN/inf refused, keeping the
    /// old ones).
    pub fn set_weights(&mut self, weights: &PolicyWeights) -> anyhow::Result<()> {
        self.check_network(weights.network)?;
        self.install(weights.version, weights.to_tensors()?)
    }

    /// [`ActorPolicy::set_weights`] from an encoded payload, read where it lies, checked
    /// against its CRC32 `checksum` when given. On the CPU in fp32 each value is copied
    /// once, from the payload into a spare parameter set in the network's layout that
    /// then takes the place of the current one (allocated once); elsewhere through new
    /// tensors.
    pub fn set_weights_encoded(
        &mut self,
        weights: &EncodedWeights,
        checksum: Option<u32>,
    ) -> anyhow::Result<()> {
        self.check_network(weights.network)?;
        if self.runtime.device != Device::Cpu || self.runtime.compute != Kind::Float {
            if let Some(checksum) = checksum {
                weights.check_checksum(checksum)?;
            }
            return self.install(weights.version, weights.to_tensors()?);
        }
        if self.spare.len() != self.params.len() {
            self.spare = self
                .params
                .iter()
                .map(|p| p.f_empty_like())
                .collect::<Result<_, _>>()?;
        }
        weights.write_into(&mut self.spare, checksum)?;
        std::mem::swap(&mut self.params, &mut self.spare);
        self.version = weights.version;
        self.cache.clear();
        Ok(())
    }

    fn check_network(&self, theirs: NetworkConfig) -> anyhow::Result<()> {
        let ours = self.arch.config();
        ensure!(
            theirs == ours,
            "policy weights are for a network with {theirs}; this policy has {ours}"
        );
        Ok(())
    }

    /// Makes fp32 CPU `tensors` (already checked) the parameters.
    fn install(&mut self, version: u64, tensors: Vec<Tensor>) -> anyhow::Result<()> {
        self.params = tensors
            .into_iter()
            .map(|t| self.runtime.adopt(t))
            .collect::<anyhow::Result<Vec<_>>>()?;
        self.version = version;
        self.cache.clear();
        Ok(())
    }

    /// Version of the weights in use.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// min_k Qbar_k(s, a) for every action of one HWC frame (no Mask).
    pub fn q_values(&mut self, frame: &[u8]) -> anyhow::Result<Vec<f32>> {
        if let Some((_, q)) = self.cache.iter().find(|(image, _)| **image == *frame) {
            return Ok(q.clone());
        }
        if frame.len() != OBS_BYTES {
            bail!(
                "policy needs one 64x64 frame ({OBS_BYTES} bytes), got {} bytes",
                frame.len()
            );
        }
        let q = {
            let _guard = tch::no_grad_guard();
            let maps = self
                .arch
                .forward(&self.params, &self.arch.input(&self.runtime, frame, 1)?)?;
            to_vec(&losses::min_over_critics(&maps)?.f_view([-1])?)?
        };
        if self.cache.len() == self.cache_states {
            self.cache.remove(0);
        }
        self.cache.push((frame.into(), q.clone()));
        Ok(q)
    }

    /// This policy with `loss` (the learner's) in place of the config's.
    pub fn with_loss(mut self, loss: Box<dyn Loss>) -> Self {
        self.loss = loss;
        self
    }

    /// The last forward failure, if any, taken out. [`ActorPolicy::explore`],
    /// [`ActorPolicy::greedy`] and [`ActorPolicy::initial_priority`] cannot return
    /// errors; on a failed forward (a wrong image size or a libtorch error) they act
    /// uniformly in W_I, resp. give priority NaN (the replay then uses its max), and
    /// keep the error here.
    pub fn take_error(&mut self) -> Option<anyhow::Error> {
        self.error.take()
    }

    /// The exploration policy on a frame: see [`ActorPolicy::explore_from`].
    pub fn explore<R: Rng + ?Sized>(
        &mut self,
        frame: &[u8],
        mask: &WorkspaceMask,
        rng: &mut R,
    ) -> u16 {
        match self.q_values(frame) {
            Ok(q) => self.explore_from(&q, mask, rng),
            Err(error) => {
                self.error = Some(error);
                self.uniform(mask, rng)
            }
        }
    }

    /// With probability epsilon a uniform pixel among those inside W_I (all pixels when
    /// the mask is off or W_I holds none), else a sample of softmax(Mask(q) / T), T the
    /// softmax temperature.
    pub fn explore_from<R: Rng + ?Sized>(
        &self,
        q: &[f32],
        mask: &WorkspaceMask,
        rng: &mut R,
    ) -> u16 {
        if rng.random::<f64>() < self.epsilon {
            return self.uniform(mask, rng);
        }
        self.sample_softmax(q, mask, rng)
    }

    /// A sample of softmax(Mask(q) / T).
    fn sample_softmax<R: Rng + ?Sized>(&self, q: &[f32], mask: &WorkspaceMask, rng: &mut R) -> u16 {
        let logits = self.masked(q, mask);
        let top = logits.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let t = self.softmax_temperature;
        let weights: Vec<f64> = logits
            .iter()
            .map(|&l| (f64::from(l - top) / t).exp())
            .collect();
        let mut u = rng.random::<f64>() * weights.iter().sum::<f64>();
        for (i, w) in weights.iter().enumerate() {
            if u < *w {
                return i as u16;
            }
            u -= w;
        }
        argmax(&logits) as u16
    }

    /// A uniform action whose pixel lies inside W_I, on any map (any action when the
    /// mask is off or W_I is empty).
    fn uniform<R: Rng + ?Sized>(&self, mask: &WorkspaceMask, rng: &mut R) -> u16 {
        let inside = mask.count() as usize * self.maps;
        if !self.mask || inside == 0 {
            return rng.random_range(0..self.actions()) as u16;
        }
        let nth = rng.random_range(0..inside);
        (0..self.actions())
            .filter(|&i| mask.contains(i % NUM_ACTIONS))
            .nth(nth)
            .unwrap_or(0) as u16
    }

    /// argmax Mask(min_k Qbar_k(s, .)) on a frame (evaluation).
    pub fn greedy(&mut self, frame: &[u8], mask: &WorkspaceMask) -> u16 {
        let q = self.q_values(frame);
        self.greedy_or_keep_error(q, mask)
    }

    /// [`Self::greedy`] on `observation`'s frame.
    pub fn greedy_observed(&mut self, observation: &Observation, mask: &WorkspaceMask) -> u16 {
        let q = self.observed_q(observation);
        self.greedy_or_keep_error(q, mask)
    }

    fn greedy_or_keep_error(&mut self, q: anyhow::Result<Vec<f32>>, mask: &WorkspaceMask) -> u16 {
        match q {
            Ok(q) => self.greedy_from(&q, mask),
            Err(error) => {
                self.error = Some(error);
                self.greedy_from(&vec![0.0; self.actions()], mask)
            }
        }
    }

    /// [`Self::q_values`] of `observation`'s frame.
    fn observed_q(&mut self, observation: &Observation) -> anyhow::Result<Vec<f32>> {
        self.q_values(&observation.frame()?)
    }

    /// argmax of Mask(q) (of q when the mask is off).
    pub fn greedy_from(&self, q: &[f32], mask: &WorkspaceMask) -> u16 {
        argmax(&self.masked(q, mask)) as u16
    }

    /// [`Self::greedy`] over the actions `check` finds the arm can reach: the best of
    /// Mask(q) that it passes (the plain argmax when it passes none it tried).
    /// Q carries the heuristic prior of `heuristic`'s ranking ([`Self::with_prior`]).
    pub fn greedy_reachable(
        &mut self,
        observation: &Observation,
        mask: &WorkspaceMask,
        check: &mut ReachCheck,
        heuristic: &HeuristicPolicy,
    ) -> u16 {
        match self.observed_q(observation) {
            Ok(q) => {
                let q = self.with_prior(q, observation, heuristic);
                self.greedy_reachable_from(&q, mask, observation, check)
            }
            Err(error) => {
                self.error = Some(error);
                self.greedy_from(&vec![0.0; self.actions()], mask)
            }
        }
    }

    /// The best of Mask(q) that `check` passes in `observation` (the argmax when it
    /// passes none it tried).
    pub fn greedy_reachable_from(
        &self,
        q: &[f32],
        mask: &WorkspaceMask,
        observation: &Observation,
        check: &mut ReachCheck,
    ) -> u16 {
        let first = self.greedy_from(q, mask);
        let reached = self.reachable_or(first, q, mask, observation, check);
        reached.taken.flat() as u16
    }

    /// [`Self::explore`] where the softmax sample is passed over for the best of Mask(q)
    /// that `check` finds the arm can reach, when the arm cannot reach it; the epsilon
    /// share stays uniform in W_I (unchecked: the replay still sees unreachable picks).
    /// The choice (what the replay stores) and the pick taken for it (its aim, where the
    /// episode has one: the aim is part of how a choice is carried out). `frame` is
    /// `observation`'s ([`Observation::frame`]), which the actor has already built. Q
    /// carries the heuristic prior of `heuristic`'s ranking ([`Self::with_prior`]).
    pub fn explore_reachable<R: Rng + ?Sized>(
        &mut self,
        observation: &Observation,
        frame: &[u8],
        mask: &WorkspaceMask,
        rng: &mut R,
        check: &mut ReachCheck,
        heuristic: &HeuristicPolicy,
    ) -> Reached {
        match self.q_values(frame) {
            Ok(q) => {
                let q = self.with_prior(q, observation, heuristic);
                self.explore_reachable_from(&q, mask, observation, rng, check)
            }
            Err(error) => {
                self.error = Some(error);
                Reached::as_is(Action::from_flat(usize::from(self.uniform(mask, rng))))
            }
        }
    }

    /// `q` with the heuristic prior: the k-th action of `heuristic`'s ranking in
    /// `observation` gets `heuristic_prior` / 2^k more ([`LearnerConfig::heuristic_prior`];
    /// `q` itself where it is 0).
    pub fn with_prior(
        &self,
        mut q: Vec<f32>,
        observation: &Observation,
        heuristic: &HeuristicPolicy,
    ) -> Vec<f32> {
        if self.heuristic_prior > 0.0 {
            let mut bonus = self.heuristic_prior;
            for action in heuristic.ranked(observation) {
                if let Some(value) = q.get_mut(action.flat()) {
                    *value += bonus;
                }
                bonus /= 2.0;
            }
        }
        q
    }

    /// Sets the heuristic prior ([`LearnerConfig::heuristic_prior`], checked there).
    pub(crate) fn set_heuristic_prior(&mut self, prior: f32) {
        self.heuristic_prior = prior;
    }

    /// [`Self::explore_reachable`] from Q-values at hand.
    pub fn explore_reachable_from<R: Rng + ?Sized>(
        &self,
        q: &[f32],
        mask: &WorkspaceMask,
        observation: &Observation,
        rng: &mut R,
        check: &mut ReachCheck,
    ) -> Reached {
        if rng.random::<f64>() < self.epsilon {
            return Reached::as_is(Action::from_flat(usize::from(self.uniform(mask, rng))));
        }
        let sampled = self.sample_softmax(q, mask, rng);
        self.reachable_or(sampled, q, mask, observation, check)
    }

    /// `first` when `check` passes it, else the best of Mask(q) that it passes; `first`
    /// when it passes none it tried; with the pick taken for it.
    fn reachable_or(
        &self,
        first: u16,
        q: &[f32],
        mask: &WorkspaceMask,
        observation: &Observation,
        check: &mut ReachCheck,
    ) -> Reached {
        let logits = self.masked(q, mask);
        let mut order: Vec<usize> = (0..logits.len())
            .filter(|&i| logits[i] > f32::NEG_INFINITY)
            .collect();
        order.sort_by(|&a, &b| logits[b].total_cmp(&logits[a]).then(a.cmp(&b)));
        let candidates = std::iter::once(usize::from(first))
            .chain(order)
            .map(Action::from_flat);
        check
            .first_reached(observation, candidates)
            .unwrap_or(Reached::as_is(Action::from_flat(usize::from(first))))
    }

    /// Ape-X initial priority of a transition: the loss's priority with this policy's target
    /// critics in place of the online ones ([`Loss::priorities`]). Q(s) comes from the cache
    /// (the policy just acted in s); Q(s') is computed only when bootstrapping
    /// (discount != 0) and is then cached for the next action.
    pub fn initial_priority(&mut self, transition: &Transition) -> f32 {
        let result = (|| {
            let q = self.q_values(&transition.obs)?;
            let next = if transition.discount != 0.0 {
                Some(self.q_values(&transition.next_obs)?)
            } else {
                None
            };
            self.priority_from(
                &q,
                transition.action,
                transition.reward,
                transition.discount,
                next.as_deref()
                    .map(|q_next| (q_next, &transition.next_mask)),
            )
        })();
        result.unwrap_or_else(|error| {
            self.error = Some(error);
            f32::NAN
        })
    }

    /// The loss's priority of one transition from Q-values already at hand: `q` at s,
    /// `next` = (Q-values, mask) at s' (`None` at episode end: no bootstrap), through the
    /// learner's own [`Loss`] on a batch of one.
    pub fn priority_from(
        &self,
        q: &[f32],
        action: u16,
        reward: f32,
        discount: f32,
        next: Option<(&[f32], &WorkspaceMask)>,
    ) -> anyhow::Result<f32> {
        let (q_next, discount, bias) = match next {
            Some((q_next, mask)) if discount != 0.0 => {
                let bias = self
                    .masked_target
                    .then(|| losses::mask_bias(1, self.maps, self.mask_bias, |i| mask.contains(i)));
                (q_next.to_vec(), discount, bias)
            }
            _ => (vec![0.0; self.actions()], 0.0, None),
        };
        ensure!(
            q.len() == self.actions() && q_next.len() == self.actions(),
            "Q-values of {} and {} actions, expected {}",
            q.len(),
            q_next.len(),
            self.actions()
        );
        let map = |v: &[f32]| Ok::<_, anyhow::Error>(Tensor::f_from_slice(v)?.f_view([1, -1])?);
        let y = self.loss.targets(
            &[map(&q_next)?],
            &Tensor::f_from_slice(&[reward])?,
            &Tensor::f_from_slice(&[discount])?,
            bias.as_deref().map(map).transpose()?.as_ref(),
        )?;
        let q_taken = Tensor::f_from_slice(&[q[action as usize]])?;
        Ok(self.loss.priorities(&[q_taken], &y)?.f_double_value(&[0])? as f32)
    }

    /// Mask(q) as the values an action is chosen by. With the mask on and W_I not empty,
    /// the pixels outside it are left out (-inf) whatever their Q-values: huge or
    /// infinite values, from a buggy or hostile learner's weights, cannot pull the
    /// choice out of W_I. NaN counts as -inf, +inf as the largest finite value.
    /// Actions per image: every map's pixels.
    fn actions(&self) -> usize {
        self.maps * NUM_ACTIONS
    }

    fn masked(&self, q: &[f32], mask: &WorkspaceMask) -> Vec<f32> {
        let restrict = self.mask && mask.count() > 0;
        let bias = losses::mask_bias(1, self.maps, self.mask_bias, |i| {
            self.mask && mask.contains(i)
        });
        q.iter()
            .zip(bias)
            .enumerate()
            .map(|(i, (v, b))| {
                let value = v + b;
                if (restrict && !mask.contains(i % NUM_ACTIONS)) || value.is_nan() {
                    f32::NEG_INFINITY
                } else {
                    value.min(f32::MAX)
                }
            })
            .collect()
    }
}

fn argmax(values: &[f32]) -> usize {
    values
        .iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, &v)| {
            if v > best.1 { (i, v) } else { best }
        })
        .0
}
