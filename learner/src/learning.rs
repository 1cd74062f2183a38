//! The learner: online critics trained by Adam on replay batches, and their slow
//! (Polyak) copy, the target critics, which give the TD targets and the actors' policy.

use anyhow::{Context, bail, ensure};
use tch::{Kind, Tensor};
use unload_types::transition::NUM_ACTIONS;
use unload_types::{Batch, mask_bit};

use unload_networks::device::to_vec;
use unload_networks::losses::{self, Loss};
use unload_networks::{Architecture, LearnerConfig, PolicyWeights, Runtime};

use crate::adam::Adam;
use crate::random_shift::random_shift;
use rand::SeedableRng;

/// What one update did.
#[derive(Clone, Debug, PartialEq)]
pub struct UpdateStats {
    /// Updates done, this one included.
    pub updates: u64,
    /// Loss before the step (sum over critics of the weighted MSE).
    pub loss: f32,
    /// Mean over the batch of min_k Q_k(s, a) before the step.
    pub mean_q: f32,
    /// Mean TD target y.
    pub mean_target: f32,
    /// L2 norm of the gradient over all parameters.
    pub grad_norm: f32,
    /// New priority |y - min_k Q_k(s, a)| per transition, in batch order.
    pub priorities: Vec<f32>,
}

/// Online and target critics with their optimizer.
pub struct Learner {
    pub(crate) config: LearnerConfig,
    pub(crate) arch: Architecture,
    pub(crate) runtime: Runtime,
    /// fp32 masters (gradients tracked).
    pub(crate) online: Vec<Tensor>,
    /// fp32 Polyak copy of `online` (encoder and decoders).
    pub(crate) target: Vec<Tensor>,
    pub(crate) adam: Adam,
    pub(crate) updates: u64,
    /// TD targets, loss and priorities ([`losses::of`] unless [`Learner::with_loss`]).
    pub(crate) loss: Box<dyn Loss>,
}

/// A batch on the device, in the compute kind.
struct BatchTensors {
    obs: Tensor,
    next_obs: Tensor,
    actions: Tensor,
    rewards: Tensor,
    discounts: Tensor,
    weights: Tensor,
    /// Mask bias of s' (b inside W_I), when the masked target is on.
    next_bias: Option<Tensor>,
}

impl Learner {
    /// Fresh critics (Xavier-uniform from `config.seed`), target = online, zero Adam state.
    pub fn new(config: LearnerConfig) -> anyhow::Result<Self> {
        config.validate()?;
        let arch = Architecture::new(config.network);
        let params = arch.init_params(config.seed);
        Self::from_parts(config, &params, &params, None, 0)
    }

    /// Builds a learner from CPU fp32 parameters (and optionally saved Adam state).
    pub(crate) fn from_parts(
        config: LearnerConfig,
        online: &[Tensor],
        target: &[Tensor],
        adam_state: Option<(u64, Vec<Tensor>, Vec<Tensor>)>,
        updates: u64,
    ) -> anyhow::Result<Self> {
        let arch = Architecture::new(config.network);
        let runtime = Runtime::new(&config)?;
        let place = |ts: &[Tensor]| {
            ts.iter()
                .map(|t| runtime.place(&t.f_to_kind(Kind::Float)?))
                .collect::<anyhow::Result<Vec<_>>>()
        };
        let online = place(online)?
            .into_iter()
            .map(|t| Ok(t.f_set_requires_grad(true)?))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let target = place(target)?;
        let mut adam = Adam::new(
            &online,
            config.learning_rate,
            config.adam_beta1,
            config.adam_beta2,
            config.adam_epsilon,
        )?;
        if let Some((step, m, v)) = adam_state {
            adam.step = step;
            adam.m = place(&m)?;
            adam.v = place(&v)?;
        }
        Ok(Self {
            loss: losses::of(&config),
            config,
            arch,
            runtime,
            online,
            target,
            adam,
            updates,
        })
    }

    /// This learner with `loss` in place of the config's.
    pub fn with_loss(mut self, loss: Box<dyn Loss>) -> Self {
        self.loss = loss;
        self
    }

    /// The configuration.
    pub fn config(&self) -> &LearnerConfig {
        &self.config
    }

    /// Resolved device, precision and layout.
    pub fn runtime(&self) -> Runtime {
        self.runtime
    }

    /// The critics' layer structure.
    pub fn architecture(&self) -> &Architecture {
        &self.arch
    }

    /// Updates done so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Online parameters (fp32 masters), in [`Architecture::param_specs`] order.
    pub fn online_params(&self) -> &[Tensor] {
        &self.online
    }

    /// Target parameters, same order.
    pub fn target_params(&self) -> &[Tensor] {
        &self.target
    }

    /// The target critics as plain data for the actors, versioned by the update count.
    pub fn policy_weights(&self) -> anyhow::Result<PolicyWeights> {
        PolicyWeights::from_tensors(self.updates, self.config.network, &self.target)
    }

    /// One step: TD targets from the target critics at s', the loss of the online
    /// critics at (s, a), backward, Adam, then target <- lerp(target, online, tau), and
    /// a reset where one is due (`reset_every_updates`).
    /// A non-finite loss or gradient is an error and leaves every weight, the Adam
    /// state and the update counter as they were.
    pub fn update(&mut self, batch: &Batch) -> anyhow::Result<UpdateStats> {
        let shifted;
        let batch = match self.config.random_shift {
            0 => batch,
            pad => {
                // The draw depends on the seed and the update alone: a resumed run repeats it.
                let stream =
                    self.config.seed ^ (self.updates + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(stream);
                shifted = random_shift(batch, pad, &mut rng);
                &shifted
            }
        };
        let (t, y, q) = self.td_pass(batch)?;
        let loss = self.loss.loss(&q, &y, &t.weights)?;
        let loss_value = loss.f_double_value(&[])?;
        if !loss_value.is_finite() {
            bail!(
                "loss is {loss_value} at update {}: NaN/inf in the batch or the weights; no step \
                 was taken, the weights are those after update {}",
                self.updates + 1,
                self.updates
            );
        }
        loss.f_backward()?;
        let grad_norm = self.grad_norm()?;
        if !grad_norm.is_finite() {
            for p in &mut self.online {
                p.zero_grad();
            }
            bail!(
                "gradient norm is {grad_norm} at update {} (loss {loss_value}): NaN/inf \
                 gradients; no step was taken, the weights are those after update {}",
                self.updates + 1,
                self.updates
            );
        }
        self.adam.step(&mut self.online)?;
        self.polyak()?;
        self.updates += 1;
        self.reset_if_due()?;
        let q_min = losses::min_over_critics(&q)?;
        Ok(UpdateStats {
            updates: self.updates,
            loss: loss_value as f32,
            mean_q: q_min.f_mean(Kind::Float)?.f_double_value(&[])? as f32,
            mean_target: y.f_mean(Kind::Float)?.f_double_value(&[])? as f32,
            grad_norm: grad_norm as f32,
            priorities: to_vec(&self.loss.priorities(&q, &y)?)?,
        })
    }

    /// The loss the next update would see on `batch`, without changing anything.
    pub fn loss(&self, batch: &Batch) -> anyhow::Result<f32> {
        let _guard = tch::no_grad_guard();
        let (t, y, q) = self.td_pass(batch)?;
        Ok(self.loss.loss(&q, &y, &t.weights)?.f_double_value(&[])? as f32)
    }

    /// The TD targets y and the priorities |y - min_k Q_k(s, a)| the next update would
    /// compute on `batch`, in batch order, without changing anything.
    pub fn targets_and_priorities(&self, batch: &Batch) -> anyhow::Result<(Vec<f32>, Vec<f32>)> {
        let _guard = tch::no_grad_guard();
        let (_, y, q) = self.td_pass(batch)?;
        Ok((to_vec(&y)?, to_vec(&self.loss.priorities(&q, &y)?)?))
    }

    /// The batch on the device, its TD targets y (no gradient) and the online critics'
    /// Q(s, a) (with gradients unless the caller holds a no-grad guard).
    fn td_pass(&self, batch: &Batch) -> anyhow::Result<(BatchTensors, Tensor, Vec<Tensor>)> {
        let t = self.batch_tensors(batch)?;
        let y = self.targets(&t)?;
        let q = self.taken_q(&self.online, &t)?;
        Ok((t, y, q))
    }

    /// The K online Q maps of `n` HWC frames, fp32 on the CPU, `[n, 4096]` each.
    pub fn online_q(&self, obs: &[u8], n: usize) -> anyhow::Result<Vec<Tensor>> {
        let _guard = tch::no_grad_guard();
        let maps = self.maps(&self.online, &self.arch.input(&self.runtime, obs, n)?)?;
        maps.iter()
            .map(|m| Ok(m.f_to_device(tch::Device::Cpu)?))
            .collect()
    }

    /// Forward in the compute kind, maps returned in fp32.
    fn maps(&self, params: &[Tensor], x: &Tensor) -> anyhow::Result<Vec<Tensor>> {
        let params = self.runtime.compute_params(params)?;
        self.arch
            .forward(&params, x)?
            .iter()
            .map(|m| Ok(m.f_to_kind(Kind::Float)?))
            .collect()
    }

    fn taken_q(&self, params: &[Tensor], t: &BatchTensors) -> anyhow::Result<Vec<Tensor>> {
        losses::taken(&self.maps(params, &t.obs)?, &t.actions)
    }

    fn targets(&self, t: &BatchTensors) -> anyhow::Result<Tensor> {
        let _guard = tch::no_grad_guard();
        let next = self.maps(&self.target, &t.next_obs)?;
        self.loss
            .targets(&next, &t.rewards, &t.discounts, t.next_bias.as_ref())
    }

    fn grad_norm(&self) -> anyhow::Result<f64> {
        // One read-only pass per gradient: the norm of the per-tensor norms.
        let norms = self
            .online
            .iter()
            .map(|p| Ok(p.f_grad()?.f_norm()?))
            .collect::<anyhow::Result<Vec<_>>>()?;
        Ok(Tensor::f_stack(&norms, 0)?.f_norm()?.f_double_value(&[])?)
    }

    fn polyak(&mut self) -> anyhow::Result<()> {
        let _guard = tch::no_grad_guard();
        for (target, online) in self.target.iter_mut().zip(&self.online) {
            let _ = target.f_lerp_(online, self.config.tau)?;
        }
        Ok(())
    }

    fn batch_tensors(&self, batch: &Batch) -> anyhow::Result<BatchTensors> {
        let n = batch.len();
        ensure!(n > 0, "empty batch");
        for (field, len) in [
            ("rewards", batch.rewards.len()),
            ("discounts", batch.discounts.len()),
            ("weights", batch.weights.len()),
        ] {
            ensure!(len == n, "batch has {n} actions but {len} {field}");
        }
        ensure!(
            batch.next_mask.len() == n * Batch::MASK_STRIDE,
            "batch has {n} actions but {} mask words (expected {})",
            batch.next_mask.len(),
            n * Batch::MASK_STRIDE
        );
        let maps = self.config.network.q_maps;
        let actions_per_image = maps * NUM_ACTIONS;
        if let Some(bad) = batch
            .actions
            .iter()
            .find(|&&a| a as usize >= actions_per_image)
        {
            bail!(
                "batch action {bad} is not one of the {maps} Q maps' actions (0..{actions_per_image})"
            );
        }
        let device = self.runtime.device;
        let floats = |v: &[f32]| -> anyhow::Result<Tensor> {
            Ok(Tensor::f_from_slice(v)?.f_to_device(device)?)
        };
        let actions: Vec<i64> = batch.actions.iter().map(|&a| a as i64).collect();
        let next_bias = if self.config.uses_masked_target() {
            let bias = losses::mask_bias(n, maps, self.config.mask_bias, |i| {
                mask_bit(&batch.next_mask, i)
            });
            Some(floats(&bias)?.f_view([n as i64, actions_per_image as i64])?)
        } else {
            None
        };
        Ok(BatchTensors {
            obs: self
                .arch
                .input(&self.runtime, &batch.obs, n)
                .context("batch obs")?,
            next_obs: self
                .arch
                .input(&self.runtime, &batch.next_obs, n)
                .context("batch next_obs")?,
            actions: Tensor::f_from_slice(&actions)?.f_to_device(device)?,
            rewards: floats(&batch.rewards)?,
            discounts: floats(&batch.discounts)?,
            weights: floats(&batch.weights)?,
            next_bias,
        })
    }
}
