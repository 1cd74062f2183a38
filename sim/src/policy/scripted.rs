//! The scripted reference policy: the top parcel, in the middle of its visible front face,
//! a few pixels above the face's centre row.

use super::Policy;
use crate::config::{Approach, ColumnOrder, EpisodeConfig, ScriptedConfig};
use crate::env::{Action, Observation};

/// The paper's scripted heuristic, read off the observation's segmentation and point map.
#[derive(Debug, Clone)]
pub struct ScriptedPolicy {
    config: ScriptedConfig,
    /// The channel it picks on: the front approach's.
    channel: usize,
}

/// The visible front face of one parcel.
struct Face {
    id: i32,
    /// Pixel indices on the face.
    pixels: Vec<usize>,
    /// Height of the face's highest visible point.
    top: f32,
    /// Mean y of the face (right = low y).
    y: f32,
}

impl ScriptedPolicy {
    /// The policy with its settings, picking on channel 0.
    pub fn new(config: ScriptedConfig) -> Self {
        Self { config, channel: 0 }
    }

    /// The policy of episodes of `episode`: its settings, picking on the front
    /// approach's channel (channel 0 where the episode has no front approach).
    pub fn for_episode(episode: &EpisodeConfig) -> Self {
        let channel = episode
            .approaches
            .iter()
            .position(|&a| a == Approach::Front)
            .unwrap_or(0);
        Self {
            config: episode.scripted.clone(),
            channel,
        }
    }

    /// The front faces of the parcels seen in `observation`, ordered by id.
    fn faces(&self, observation: &Observation) -> Vec<Face> {
        let xyz = |i: usize| &observation.xyz[3 * i..3 * i + 3];
        super::front_faces(observation, self.config.face_tolerance, |_| true)
            .into_iter()
            .map(|(id, pixels)| {
                let top = pixels
                    .iter()
                    .map(|&i| xyz(i)[2])
                    .fold(f32::NEG_INFINITY, f32::max);
                let y = pixels.iter().map(|&i| xyz(i)[1]).sum::<f32>() / pixels.len() as f32;
                Face { id, pixels, top, y }
            })
            .collect()
    }
}

impl Policy for ScriptedPolicy {
    fn act(&mut self, observation: &Observation) -> Action {
        let faces = self.faces(observation);
        let highest = faces
            .iter()
            .map(|f| f.top)
            .fold(f32::NEG_INFINITY, f32::max);
        let Some(face) = faces
            .iter()
            .filter(|f| f.top >= highest - self.config.height_tolerance)
            .min_by(|a, b| {
                let by_y = a.y.total_cmp(&b.y).then(b.id.cmp(&a.id));
                match self.config.first {
                    ColumnOrder::Right => by_y,
                    ColumnOrder::Left => by_y.reverse(),
                }
            })
        else {
            // Nothing to see: any pixel (the episode removes the top parcel).
            return Action::from_index(0);
        };
        let aim = super::aim_at_face(&face.pixels, self.config.rows_above as f32);
        Action::at(self.channel, aim.index())
    }
}
