//! The `messy` family: catalogue cartons dropped onto a heap at least two deep between
//! the x of `cartons.heap_x` (within the arm's reach), each turned about the vertical, tipped a little about its depth
//! axis and let fall from a little above the highest point under it, where something lies
//! under its centre; the physics then settles them, so they lean, tip and lie on each
//! other.

use super::heightmap::Heightmap;
use super::{MAX_PARCELS, ParcelSpawn, looks};
use crate::config::{MESSY_LOWEST_TOP, SceneConfig, orientations};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rapier3d::math::{Mat3, Rot3};

/// Height-field resolution (m).
const CELL: f32 = 0.02;
/// Random drop points tried per carton; it falls at the lowest that can carry it.
const CANDIDATES: usize = 32;
/// Cartons in a row that found no room before the heap counts as full.
const MISSES: usize = 200;
/// How far below its resting height the support under a carton's centre may lie (m).
const LEAN: f32 = 0.02;
/// The middle part of a carton's footprint (a fraction of each half extent) that must
/// lie on what carries it.
const SUPPORT: f32 = 0.5;

/// Whether the middle of a footprint centred at `at` (half extents `half`) lies on
/// something within [`LEAN`] of `rest`: at its centre and at the corners and edge
/// midpoints of its middle [`SUPPORT`] (a centre alone carries towers that topple).
fn supported(tops: &Heightmap, at: [f32; 2], half: [f32; 2], rest: f32) -> bool {
    [-1.0f32, 0.0, 1.0].iter().all(|&i| {
        [-1.0f32, 0.0, 1.0].iter().all(|&j| {
            let point = [at[0] + i * SUPPORT * half[0], at[1] + j * SUPPORT * half[1]];
            tops.height_at(point) >= rest - LEAN
        })
    })
}

pub(crate) fn heap(scene: &SceneConfig, rng: &mut ChaCha8Rng) -> Vec<ParcelSpawn> {
    let region = scene.region();
    let c = &scene.cartons;
    let [front, back] = c.heap_x;
    // The bounding boxes' tops (where the next carton lands) and the tops of the
    // cartons' middle halves (what can carry a centre of mass).
    let mut field = Heightmap::new([front, back], region.y, CELL);
    let mut tops = Heightmap::new([front, back], region.y, CELL);
    // Heaps differ in height from episode to episode.
    let top = region.top * rng.random_range(MESSY_LOWEST_TOP..=1.0);
    let mut parcels = Vec::new();
    let mut misses = 0;
    while misses < MISSES && parcels.len() < MAX_PARCELS {
        let size = c.sizes[rng.random_range(0..c.sizes.len())];
        let [w, h, d] = orientations(size)[rng.random_range(0..6)];
        let yaw = rng.random_range(-c.max_yaw..=c.max_yaw);
        let tilt = rng.random_range(-c.max_tilt..=c.max_tilt);
        let rotation = Rot3::from_rotation_z(yaw) * Rot3::from_rotation_x(tilt);
        let m = Mat3::from_quat(rotation);
        // Half extents of the turned carton's bounding box.
        let extent =
            m.x_axis.abs() * (d / 2.0) + m.y_axis.abs() * (w / 2.0) + m.z_axis.abs() * (h / 2.0);
        let half = [extent.x, extent.y];
        let room_x = [front + half[0], back - half[0]];
        let room_y = [region.y[0] + half[1], region.y[1] - half[1]];
        if room_x[0] > room_x[1] || room_y[0] > room_y[1] {
            misses += 1;
            continue;
        }
        // Where it lands: the lowest of a few random drop points where it fits under the
        // heap's top and something lies under its centre (it may land askew, but no tower
        // topples onto the floor).
        let landing = (0..CANDIDATES)
            .map(|_| {
                let at = [
                    rng.random_range(room_x[0]..=room_x[1]),
                    rng.random_range(room_y[0]..=room_y[1]),
                ];
                (at, field.rest(field.cells(at, half)))
            })
            .filter(|&(at, rest)| rest + 2.0 * extent.z <= top && supported(&tops, at, half, rest))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((at, rest)) = landing else {
            misses += 1;
            continue;
        };
        misses = 0;
        let floor_of_box = rest + c.drop_height;
        field.raise(field.cells(at, half), floor_of_box + 2.0 * extent.z);
        tops.raise(
            tops.cells(at, [half[0] / 2.0, half[1] / 2.0]),
            floor_of_box + 2.0 * extent.z,
        );
        let center = [at[0], at[1], floor_of_box + extent.z];
        let mass = rng.random_range(c.density[0]..=c.density[1]) * w * h * d;
        let look = looks::carton_look(scene, rng, w, h);
        let mut spawn = ParcelSpawn::upright(parcels.len(), center, [d, w, h], mass, look);
        spawn.rotation = rotation.to_array();
        parcels.push(spawn);
    }
    parcels
}
