//! Which sample rays can see a box: its projected outline, row by row.

use std::ops::RangeInclusive;

use nalgebra::Vector3;

use super::pinhole::{CameraPose, Pinhole};
use super::scene_box::SceneBox;

/// Corner pairs `(i, j)` of the 12 box edges, corner `i` having bit 0/1/2 set for the
/// `+x`/`+y`/`+z` side.
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// Slack in samples around the outline, far above the rounding error of projection.
const SLACK: f32 = 0.05;

/// The samples of a grid (sample `k` has its centre at `k + 0.5`) that may see a box.
pub(super) struct Footprint {
    rows: RangeInclusive<usize>,
    /// The projected outline, or `None` where the box straddles the camera plane and
    /// every column may see it.
    outline: Option<Outline>,
    width: usize,
}

impl Footprint {
    /// The footprint of `b` on the sample grid of `samples`, or `None` if no part of the
    /// box lies within the clip range `[near, far]` and the grid.
    pub(super) fn new(
        b: &SceneBox,
        pose: &CameraPose,
        samples: &Pinhole,
        near: f32,
        far: f32,
    ) -> Option<Self> {
        let camera_corners: [Vector3<f32>; 8] = std::array::from_fn(|i| {
            let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
            let local = Vector3::new(sign(1), sign(2), sign(4)).component_mul(&b.half_extents);
            pose.camera_point(b.center + b.rotation * local)
        });
        let (z_min, z_max) = camera_corners
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p.z), hi.max(p.z))
            });
        if z_max < near || z_min > far {
            return None;
        }
        let (width, height) = (samples.width, samples.height);
        let mut corners = [[0.0; 2]; 8];
        for (corner, p) in corners.iter_mut().zip(camera_corners) {
            let Some((u, v)) = samples.project(p) else {
                // Straddles the camera plane: the projected corners do not bound it.
                return Some(Self {
                    rows: 0..=height - 1,
                    outline: None,
                    width,
                });
            };
            *corner = [u, v];
        }
        let (v_min, v_max) = corners
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), c| {
                (lo.min(c[1]), hi.max(c[1]))
            });
        let rows = centres_within(v_min, v_max, height)?;
        let edges = EDGES.map(|(i, j)| {
            let (a, b) = if corners[i][1] <= corners[j][1] {
                (corners[i], corners[j])
            } else {
                (corners[j], corners[i])
            };
            Edge {
                top: a,
                bottom: b,
                slope: (b[0] - a[0]) / (b[1] - a[1]),
            }
        });
        let (u_min, u_max) = corners
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), c| {
                (lo.min(c[0]), hi.max(c[0]))
            });
        Some(Self {
            rows,
            outline: Some(Outline {
                edges,
                u_range: [u_min, u_max],
            }),
            width,
        })
    }

    /// Rows of samples that may see the box.
    pub(super) fn rows(&self) -> RangeInclusive<usize> {
        self.rows.clone()
    }

    /// Columns of samples in `row` that may see the box: where the row's centre line
    /// crosses the outline (the projected edges bound the projected box).
    pub(super) fn cols(&self, row: usize) -> Option<RangeInclusive<usize>> {
        let Some(outline) = &self.outline else {
            return Some(0..=self.width - 1);
        };
        let y = row as f32 + 0.5;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for e in &outline.edges {
            if y < e.top[1] || y > e.bottom[1] {
                continue;
            }
            // Crossing point, or both ends for an edge along the line.
            let (x0, x1) = if e.slope.is_finite() {
                let x = e.top[0] + (y - e.top[1]) * e.slope;
                (x, x)
            } else {
                (e.top[0].min(e.bottom[0]), e.top[0].max(e.bottom[0]))
            };
            lo = lo.min(x0);
            hi = hi.max(x1);
        }
        // With slack, the line may miss every edge near a corner: take the corners' span.
        if lo > hi {
            [lo, hi] = outline.u_range;
        }
        centres_within(lo, hi, self.width)
    }
}

/// A box's projected edges and the column span of its projected corners.
struct Outline {
    edges: [Edge; 12],
    u_range: [f32; 2],
}

/// One projected edge, `top` the end with the smaller row coordinate.
struct Edge {
    top: [f32; 2],
    bottom: [f32; 2],
    /// Column change per row; not finite for an edge along a row.
    slope: f32,
}

/// Sample indices `k < size` whose centre `k + 0.5` lies in `[lo, hi]` (with slack).
fn centres_within(lo: f32, hi: f32, size: usize) -> Option<RangeInclusive<usize>> {
    let first = (lo - 0.5 - SLACK).ceil().max(0.0);
    let last = (hi - 0.5 + SLACK).floor().min(size as f32 - 1.0);
    (first <= last).then_some(first as usize..=last as usize)
}
