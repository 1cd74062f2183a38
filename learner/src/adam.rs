//! Adam over fp32 master parameters, with its moments in the open so checkpoints can
//! save and restore them exactly (tch's optimizer does not expose its state).

use tch::{Device, Kind, Tensor};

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
        let rule = AdamRule {
            beta1: self.beta1 as f32,
            beta2: self.beta2 as f32,
            epsilon: self.epsilon as f32,
            step_size: step_size as f32,
            correction2_sqrt: correction2.sqrt() as f32,
        };
        for ((p, m), v) in params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            let grad = p.f_grad()?;
            if !grad.defined() {
                continue;
            }
            if !rule.step_in_place(p, &grad, m, v) {
                let _ = m.f_lerp_(&grad, 1.0 - self.beta1)?;
                let _ = v.f_lerp_(&grad.f_square()?, 1.0 - self.beta2)?;
                // p -= step_size * m / (sqrt(v / correction2) + eps), as p += m / denom.
                let mut denom = v.f_sqrt()?;
                let _ = denom
                    .f_mul_scalar_(1.0 / correction2.sqrt())?
                    .f_add_scalar_(self.epsilon)?;
                let _ = denom.f_mul_scalar_(-1.0 / step_size)?;
                let _ = p.f_addcdiv_(m, &denom)?;
            }
            p.zero_grad();
        }
        Ok(())
    }
}

/// One Adam update with its bias corrections folded in.
struct AdamRule {
    beta1: f32,
    beta2: f32,
    epsilon: f32,
    step_size: f32,
    correction2_sqrt: f32,
}

impl AdamRule {
    /// The CPU fast path: one pass over p, grad, m, v (the tensor-op path makes nine).
    /// Returns false, touching nothing, unless all four are dense fp32 CPU tensors with
    /// the same strides.
    fn step_in_place(&self, p: &mut Tensor, grad: &Tensor, m: &mut Tensor, v: &mut Tensor) -> bool {
        let same_layout = |t: &Tensor| {
            t.device() == Device::Cpu
                && t.kind() == Kind::Float
                && t.size() == p.size()
                && t.stride() == p.stride()
        };
        if !is_dense(&p.size(), &p.stride()) {
            return false;
        }
        if ![&*p, grad, &*m, &*v].iter().all(|t| same_layout(t)) {
            return false;
        }
        let n = p.numel();
        // SAFETY: the four tensors are distinct, dense fp32 CPU storages of n elements in
        // the same memory order (checked above), and no other reference to their data is
        // alive during the loop (autograd is off under the caller's no_grad guard).
        let (p, g, m, v) = unsafe {
            (
                std::slice::from_raw_parts_mut(p.data_ptr() as *mut f32, n),
                std::slice::from_raw_parts(grad.data_ptr() as *const f32, n),
                std::slice::from_raw_parts_mut(m.data_ptr() as *mut f32, n),
                std::slice::from_raw_parts_mut(v.data_ptr() as *mut f32, n),
            )
        };
        for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            *m += (1.0 - self.beta1) * (g - *m);
            *v += (1.0 - self.beta2) * (g * g - *v);
            *p -= self.step_size * *m / (v.sqrt() / self.correction2_sqrt + self.epsilon);
        }
        true
    }
}

/// Whether `stride` lays `size` out densely with no overlap, in some dimension order
/// (contiguous and channels-last both are).
fn is_dense(size: &[i64], stride: &[i64]) -> bool {
    let mut dims: Vec<(i64, i64)> = stride
        .iter()
        .zip(size)
        .filter(|&(_, &n)| n != 1)
        .map(|(&s, &n)| (s, n))
        .collect();
    dims.sort_unstable();
    let mut expected = 1;
    for (s, n) in dims {
        if s != expected {
            return false;
        }
        expected *= n;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fused_pass_matches_the_tensor_ops() {
        let _guard = tch::no_grad_guard();
        let p0 = Tensor::randn([8, 4, 3, 3], (Kind::Float, Device::Cpu));
        let g = Tensor::randn([8, 4, 3, 3], (Kind::Float, Device::Cpu));
        let rule = AdamRule {
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            step_size: 1e-3,
            correction2_sqrt: 0.1,
        };
        let (mut p, mut m, mut v) = (p0.copy(), g.zeros_like() + 0.5, g.zeros_like() + 0.25);
        assert!(rule.step_in_place(&mut p, &g, &mut m, &mut v));
        let m_ref = (g.zeros_like() + 0.5).lerp(&g, 0.1);
        let v_ref = (g.zeros_like() + 0.25).lerp(&g.square(), 0.001);
        let p_ref = &p0 - (&m_ref * 1e-3) / (v_ref.sqrt() / 0.1 + 1e-8);
        for (a, b) in [(&p, &p_ref), (&m, &m_ref), (&v, &v_ref)] {
            assert!(f64::try_from((a - b).abs().max()).unwrap() < 1e-6);
        }
        // Another layout than the parameter's falls back to the tensor ops.
        let transposed = g.transpose(0, 1).contiguous().transpose(0, 1);
        assert!(!rule.step_in_place(&mut p, &transposed, &mut m, &mut v));
    }

    #[test]
    fn density_covers_contiguous_and_channels_last() {
        assert!(is_dense(&[2, 3, 4, 5], &[60, 20, 5, 1]));
        assert!(is_dense(&[2, 3, 4, 5], &[60, 1, 15, 3]));
        assert!(!is_dense(&[2, 3], &[6, 2]));
    }
}
