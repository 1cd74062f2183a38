//! BBF's periodic resets (Schwarzer et al., 2023): every `reset_every_updates` updates
//! the online critics shrink toward a fresh initialisation, `online <- keep x online +
//! (1 - keep) x fresh` (shrink and perturb, Ash and Adams, 2020), and Adam starts
//! again. BBF resets its last layers fully and shrinks its encoder by half; here one
//! share, `reset_keep`, applies to every layer. The reset leaves the target critics
//! (which the actors play) as they are; their Polyak steps then carry them toward the
//! shrunk online critics (with tau = 0.01, about 63 % of the way in 100 updates).

use crate::learning::Learner;

impl Learner {
    /// Resets the online critics when the update count just reached a multiple of
    /// `reset_every_updates` (never with 0). The fresh draw depends on the seed and the
    /// update count alone, so a resumed run repeats it.
    pub(crate) fn reset_if_due(&mut self) -> anyhow::Result<()> {
        let every = self.config.reset_every_updates;
        if every == 0 || self.updates == 0 || !self.updates.is_multiple_of(every) {
            return Ok(());
        }
        let stream = self.config.seed.wrapping_add(self.updates) ^ 0xB8F0_5E75_0000_0000;
        let fresh = self.arch.init_params(stream);
        let keep = self.config.reset_keep;
        let _guard = tch::no_grad_guard();
        for (online, fresh) in self.online.iter_mut().zip(&fresh) {
            let fresh = self.runtime.place(fresh)?;
            let _ = online.f_lerp_(&fresh, 1.0 - keep)?;
        }
        for moment in self.adam.m.iter_mut().chain(self.adam.v.iter_mut()) {
            let _ = moment.f_zero_()?;
        }
        self.adam.step = 0;
        Ok(())
    }
}
