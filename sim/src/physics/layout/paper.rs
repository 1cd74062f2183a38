//! The `paper` family: the task's grid of equal cubes, shifted by the episode's noise
//! offset d, one shade per parcel.

use super::ParcelSpawn;
use crate::camera::Look;
use crate::config::SceneConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Draws the episode's offset d, then one shade per parcel; parcel (row k, column j) has
/// id k * columns + j, so the last one is the top-right parcel.
pub(crate) fn wall(scene: &SceneConfig, rng: &mut ChaCha8Rng) -> Vec<ParcelSpawn> {
    let w = &scene.wall;
    let p = &scene.parcel;
    let offset = w.noise * rng.random::<f32>();
    let mut parcels = Vec::with_capacity(scene.parcel_count());
    for row in 0..w.rows {
        for column in 0..w.columns {
            let shade = rng.random_range(p.shade[0]..=p.shade[1]);
            let [x, y, z] = w.first_center;
            let center = [
                x + offset,
                y - w.column_pitch * column as f32 - offset,
                z + w.row_pitch * row as f32 + offset,
            ];
            let color = p.base_rgb.map(|c| (shade * c / 255.0).clamp(0.0, 1.0));
            let look = Look::plain(color);
            parcels.push(ParcelSpawn::upright(
                parcels.len(),
                center,
                [p.edge; 3],
                p.mass,
                look,
            ));
        }
    }
    parcels
}
