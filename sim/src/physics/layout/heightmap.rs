//! A height field over a rectangle of the floor, in square cells: how high the cartons
//! placed so far reach, for stacking the next one on top.

/// Trap: a footprint placed at a cell boundary computes its edge a rounding error past
/// it, and would otherwise touch the neighbouring cell (a one-cell gap then reads as
/// resting on the neighbour's edge).
const EDGE_TOLERANCE: f32 = 1e-4;

/// Heights over `[x0, x0 + nx * cell) x [y0, y0 + ny * cell)`.
pub(super) struct Heightmap {
    origin: [f32; 2],
    cell: f32,
    nx: usize,
    ny: usize,
    heights: Vec<f32>,
}

/// A rectangle of cells, `x` and `y` half-open index ranges.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cells {
    pub x: [usize; 2],
    pub y: [usize; 2],
}

impl Heightmap {
    /// A flat (height 0) field over `[x0, x1) x [y0, y1)`.
    pub(super) fn new(x: [f32; 2], y: [f32; 2], cell: f32) -> Self {
        let count = |[a, b]: [f32; 2]| (((b - a) / cell).floor() as usize).max(1);
        let (nx, ny) = (count(x), count(y));
        Self {
            origin: [x[0], y[0]],
            cell,
            nx,
            ny,
            heights: vec![0.0; nx * ny],
        }
    }

    /// Cells along y.
    pub(super) fn ny(&self) -> usize {
        self.ny
    }

    /// The cells a footprint centred at (x, y) with half extents (ex, ey) touches (those
    /// it covers in part included; an edge within [`EDGE_TOLERANCE`] of a cell boundary
    /// touches no cell beyond it).
    pub(super) fn cells(&self, [x, y]: [f32; 2], [ex, ey]: [f32; 2]) -> Cells {
        let cell = self.cell;
        let tolerance = EDGE_TOLERANCE / cell;
        let span = |c: f32, e: f32, o: f32, n: usize| {
            let a = (((c - e - o) / cell + tolerance).floor().max(0.0) as usize).min(n - 1);
            let b = (((c + e - o) / cell - tolerance).ceil().max(0.0) as usize).clamp(a + 1, n);
            [a, b]
        };
        Cells {
            x: span(x, ex, self.origin[0], self.nx),
            y: span(y, ey, self.origin[1], self.ny),
        }
    }

    /// The highest cell of `cells`.
    pub(super) fn rest(&self, cells: Cells) -> f32 {
        self.iter(cells)
            .map(|i| self.heights[i])
            .fold(0.0, f32::max)
    }

    /// Raises every cell of `cells` to at least `z`.
    pub(super) fn raise(&mut self, cells: Cells, z: f32) {
        for i in self.iter(cells).collect::<Vec<_>>() {
            self.heights[i] = self.heights[i].max(z);
        }
    }

    /// The height of the cell holding the point (x, y) (the nearest cell for points
    /// outside).
    pub(super) fn height_at(&self, [x, y]: [f32; 2]) -> f32 {
        let index = |v: f32, o: f32, n: usize| (((v - o) / self.cell).max(0.0) as usize).min(n - 1);
        let (ix, iy) = (
            index(x, self.origin[0], self.nx),
            index(y, self.origin[1], self.ny),
        );
        self.at(ix, iy)
    }

    /// The height of cell (ix, iy).
    pub(super) fn at(&self, ix: usize, iy: usize) -> f32 {
        self.heights[ix * self.ny + iy]
    }

    /// The world y of the low edge of cell column `iy`.
    pub(super) fn y_of(&self, iy: usize) -> f32 {
        self.origin[1] + iy as f32 * self.cell
    }

    fn iter(&self, c: Cells) -> impl Iterator<Item = usize> + '_ {
        (c.x[0]..c.x[1]).flat_map(move |ix| (c.y[0]..c.y[1]).map(move |iy| ix * self.ny + iy))
    }
}
