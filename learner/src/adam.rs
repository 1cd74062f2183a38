//! Adam over fp32 master parameters, with its moments in the open so checkpoints can
//! save and restore them exactly (tch's optimizer does not expose its state).

use tch::Tensor;

/// Adam hyperparameters and state: one first and second moment per parameter.
pub struct Adam {
    /// Step size.
    pub learning_rate: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator epsilon.
    pub epsilon: f64,
    /// Steps taken (bias correction uses it).
    pub step: u64,
    /// First moments, same shapes, layouts and device as the parameters.
    pub m: Vec<Tensor>,
    /// Second moments.
    pub v: Vec<Tensor>,
}

impl Adam {
    /// Zero moments for `params`.
    pub fn new(
        params: &[Tensor],
        learning_rate: f64,
        beta1: f64,
        beta2: f64,
        epsilon: f64,
    ) -> anyhow::Result<Self> {
        let zeros = || {
            params
                .iter()
                .map(|p| Ok(p.f_zeros_like()?))
                .collect::<anyhow::Result<Vec<_>>>()
        };
        Ok(Self {
            learning_rate,
            beta1,
            beta2,
            epsilon,
            step: 0,
            m: zeros()?,
            v: zeros()?,
        })
    }

    /// One Adam step on `params` from their `.grad()`, then zeroes the gradients.
    pub fn step(&mut self, params: &mut [Tensor]) -> anyhow::Result<()> {
        let _guard = tch::no_grad_guard();
        self.step += 1;
        let correction1 = 1.0 - self.beta1.powf(self.step as f64);
        let correction2 = 1.0 - self.beta2.powf(self.step as f64);
        let step_size = self.learning_rate / correction1;
        for ((p, m), v) in params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            let grad = p.f_grad()?;
            if !grad.defined() {
                continue;
            }
            let _ = m.f_lerp_(&grad, 1.0 - self.beta1)?;
            let _ = v.f_lerp_(&grad.f_square()?, 1.0 - self.beta2)?;
            // p -= step_size * m / (sqrt(v / correction2) + eps), as p += m / denom.
            let mut denom = v.f_sqrt()?;
            let _ = denom
                .f_mul_scalar_(1.0 / correction2.sqrt())?
                .f_add_scalar_(self.epsilon)?;
            let _ = denom.f_mul_scalar_(-1.0 / step_size)?;
            let _ = p.f_addcdiv_(m, &denom)?;
            p.zero_grad();
        }
        Ok(())
    }
}
