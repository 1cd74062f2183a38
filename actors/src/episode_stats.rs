//! What an episode achieved, in the paper's terms.

use unload_sim::StepInfo;

/// Totals over one episode.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeStats {
    /// Successful picks.
    pub picks: u32,
    /// Attempted picks whose point was outside the workspace W_I.
    pub out_of_workspace: u32,
    /// Decisions taken.
    pub decisions: u32,
    /// Sum of rewards.
    pub episode_return: f32,
}

/// Parcels in the wall: the paper normalises picks by this.
pub const PARCELS: f32 = 42.0;

impl EpisodeStats {
    /// Adds one step.
    pub fn record(&mut self, info: &StepInfo, reward: f32) {
        self.picks += u32::from(info.success);
        self.out_of_workspace += u32::from(!info.in_workspace);
        self.decisions += 1;
        self.episode_return += reward;
    }

    /// Successful picks / 42.
    pub fn normalized_picks(&self) -> f32 {
        self.picks as f32 / PARCELS
    }

    /// Attempted picks outside W_I / 42.
    pub fn normalized_out_of_workspace(&self) -> f32 {
        self.out_of_workspace as f32 / PARCELS
    }
}
