//! The `mixed` family: catalogue cartons stacked into one wall over the paper wall's
//! region. Each carton goes onto the lowest stretch of the skyline so far and rests on the
//! highest point under it, so rows come out uneven, with gaps and overhangs; a carton is
//! placed only where a carton top (or the floor) lies right under its centre of mass, in
//! width and in depth, so the wall stands.

use super::heightmap::{Cells, Heightmap};
use super::{MAX_PARCELS, ParcelSpawn, looks};
use crate::config::{SceneConfig, orientations};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Skyline resolution along the wall (m).
const CELL: f32 = 0.01;
/// Cartons tried on one stretch of the skyline before it is closed as a gap.
const TRIES: usize = 12;
/// The middle part of a carton's footprint (a fraction of each half extent) that must
/// stand on what it rests on, so that it cannot tip over an edge.
const SUPPORT: f32 = 0.5;
/// Cartons start this far above what they rest on (m): never inside it.
const CLEARANCE: f32 = 0.001;

pub(crate) fn wall(scene: &SceneConfig, rng: &mut ChaCha8Rng) -> Vec<ParcelSpawn> {
    let region = scene.region();
    let c = &scene.cartons;
    // How far up the wall is filled along y (closed gaps included): where to try next;
    // and where cartons really are, over the floor: what the next one rests on.
    let mut skyline = Heightmap::new([region.front, region.front + CELL], region.y, CELL);
    let mut tops = Heightmap::new([region.front, region.front + c.heap_depth], region.y, CELL);
    let n = skyline.ny();
    let height = |s: &Heightmap, iy: usize| s.at(0, iy);
    let lowest_edge = c
        .sizes
        .iter()
        .flatten()
        .copied()
        .fold(f32::INFINITY, f32::min);
    let mut parcels = Vec::new();
    while parcels.len() < MAX_PARCELS {
        let start = (0..n)
            .min_by(|&a, &b| height(&skyline, a).total_cmp(&height(&skyline, b)))
            .expect("the skyline has cells");
        let floor = height(&skyline, start);
        if floor + lowest_edge > region.top {
            break;
        }
        let gap_cells = (rng.random_range(c.gap[0]..=c.gap[1]) / CELL).ceil() as usize;
        let mut placed = None;
        'tries: for _ in 0..TRIES {
            let size = c.sizes[rng.random_range(0..c.sizes.len())];
            let setback = rng.random_range(0.0..=c.setback);
            // The carton's six ways of lying, from a random one on: the first that stands.
            let turn = rng.random_range(0..6);
            for k in 0..6 {
                let [w, h, d] = orientations(size)[(turn + k) % 6];
                let first = start + gap_cells;
                let last = first + (w / CELL).ceil() as usize;
                if d > c.heap_depth - c.setback || last > n {
                    continue;
                }
                let x = region.front + setback + d / 2.0;
                let y = skyline.y_of(first) + w / 2.0;
                // It rests on the highest carton under it; what lies under its middle
                // (SUPPORT of its width and depth) must be that high.
                let rest = tops.rest(tops.cells([x, y], [d / 2.0, w / 2.0]));
                let balanced = [-1.0, 0.0, 1.0].iter().all(|&i: &f32| {
                    [-1.0, 0.0, 1.0].iter().all(|&j: &f32| {
                        let at = [x + i * SUPPORT * d / 2.0, y + j * SUPPORT * w / 2.0];
                        tops.height_at(at) >= rest - 1e-4
                    })
                });
                if rest + h <= region.top && balanced {
                    placed = Some(([w, h, d], [x, y], last, rest));
                    break 'tries;
                }
            }
        }
        let Some(([w, h, d], [x, y], last, rest)) = placed else {
            // Nothing fits this stretch: close it up to its lower neighbour.
            let run_end = (start..n)
                .find(|&iy| height(&skyline, iy) > floor)
                .unwrap_or(n);
            let neighbours = [start.checked_sub(1), (run_end < n).then_some(run_end)];
            let up_to = neighbours
                .into_iter()
                .flatten()
                .map(|iy| height(&skyline, iy))
                .fold(f32::INFINITY, f32::min)
                .min(region.top);
            skyline.raise(
                Cells {
                    x: [0, 1],
                    y: [start, run_end],
                },
                up_to,
            );
            continue;
        };
        let center = [x, y, rest + CLEARANCE + h / 2.0];
        let mass = rng.random_range(c.density[0]..=c.density[1]) * w * h * d;
        let look = looks::carton_look(scene, rng, w, h);
        // Body axes: x = depth, y = width, z = height.
        parcels.push(ParcelSpawn::upright(
            parcels.len(),
            center,
            [d, w, h],
            mass,
            look,
        ));
        let top = rest + CLEARANCE + h;
        skyline.raise(
            Cells {
                x: [0, 1],
                y: [start, last],
            },
            top,
        );
        tops.raise(tops.cells([x, y], [d / 2.0, w / 2.0]), top);
    }
    parcels
}
