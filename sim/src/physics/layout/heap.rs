//! The `messy` family: catalogue cartons dropped onto a heap at least two deep behind the
//! paper wall's front, each turned about the vertical and let fall from a little above
//! the highest point under it; the physics then settles them, so those that landed on an
//! edge lean, tip and lie on each other.

use super::heightmap::Heightmap;
use super::{MAX_PARCELS, ParcelSpawn, looks};
use crate::config::{MESSY_LOWEST_TOP, SceneConfig, orientations};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Height-field resolution (m).
const CELL: f32 = 0.02;
/// Random drop points tried per carton; it falls at the lowest.
const CANDIDATES: usize = 4;
/// Cartons in a row that found no room before the heap counts as full.
const MISSES: usize = 30;

pub(super) fn heap(scene: &SceneConfig, rng: &mut ChaCha8Rng) -> Vec<ParcelSpawn> {
    let region = scene.region();
    let c = &scene.cartons;
    let back = region.front + c.heap_depth;
    let mut field = Heightmap::new([region.front, back], region.y, CELL);
    // Heaps differ in height from episode to episode.
    let top = region.top * rng.random_range(MESSY_LOWEST_TOP..=1.0);
    let mut parcels = Vec::new();
    let mut misses = 0;
    while misses < MISSES && parcels.len() < MAX_PARCELS {
        let size = c.sizes[rng.random_range(0..c.sizes.len())];
        let [w, h, d] = orientations(size)[rng.random_range(0..6)];
        let yaw = rng.random_range(-c.max_yaw..=c.max_yaw);
        let (cos, sin) = (yaw.cos().abs(), yaw.sin().abs());
        let half = [cos * d / 2.0 + sin * w / 2.0, sin * d / 2.0 + cos * w / 2.0];
        let room_x = [region.front + half[0], back - half[0]];
        let room_y = [region.y[0] + half[1], region.y[1] - half[1]];
        if room_x[0] > room_x[1] || room_y[0] > room_y[1] {
            misses += 1;
            continue;
        }
        let (at, rest) = (0..CANDIDATES)
            .map(|_| {
                let at = [
                    rng.random_range(room_x[0]..=room_x[1]),
                    rng.random_range(room_y[0]..=room_y[1]),
                ];
                (at, field.rest(field.cells(at, half)))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("at least one candidate");
        if rest + h > top {
            misses += 1;
            continue;
        }
        misses = 0;
        field.raise(field.cells(at, half), rest + c.drop_height + h);
        let center = [at[0], at[1], rest + c.drop_height + h / 2.0];
        let mass = rng.random_range(c.density[0]..=c.density[1]) * w * h * d;
        let look = looks::carton_look(scene, rng, w, h);
        let mut spawn = ParcelSpawn::upright(parcels.len(), center, [d, w, h], mass, look);
        let (s, q) = (yaw / 2.0).sin_cos();
        spawn.rotation = [0.0, 0.0, s, q];
        parcels.push(spawn);
    }
    parcels
}
