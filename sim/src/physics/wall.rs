//! Where the parcels of one episode start and what colour they are.

use crate::config::SceneConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// One parcel of the initial wall.
#[derive(Debug, Clone, PartialEq)]
pub struct ParcelSpawn {
    /// Creation index k * columns + j: the last one is the top-right parcel.
    pub id: u32,
    /// Row k (0 = bottom).
    pub row: usize,
    /// Column j (0 = +y side).
    pub column: usize,
    /// Centre in the world (m).
    pub center: [f32; 3],
    /// Linear RGB colour in 0..1.
    pub color: [f32; 3],
}

/// The wall of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct WallLayout {
    /// The noise offset d of this episode (m).
    pub offset: f32,
    /// The parcels in creation order.
    pub parcels: Vec<ParcelSpawn>,
}

impl WallLayout {
    /// Draws the episode's offset d, then one shade per parcel, from `rng`.
    pub fn generate(scene: &SceneConfig, rng: &mut ChaCha8Rng) -> Self {
        let w = &scene.wall;
        let p = &scene.parcel;
        let offset = w.noise * rng.random::<f32>();
        let mut parcels = Vec::with_capacity(scene.parcel_count());
        for row in 0..w.rows {
            for column in 0..w.columns {
                let shade = rng.random_range(p.shade[0]..=p.shade[1]);
                let [x, y, z] = w.first_center;
                parcels.push(ParcelSpawn {
                    id: parcels.len() as u32,
                    row,
                    column,
                    center: [
                        x + offset,
                        y - w.column_pitch * column as f32 - offset,
                        z + w.row_pitch * row as f32 + offset,
                    ],
                    color: p.base_rgb.map(|c| (shade * c / 255.0).clamp(0.0, 1.0)),
                });
            }
        }
        Self { offset, parcels }
    }
}
