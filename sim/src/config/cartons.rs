//! The carton catalogue of the `mixed` and `messy` scenes (`[cartons]` in
//! `assets/scene.toml`).

use super::{non_negative, positive};
use anyhow::{Result, ensure};
use serde::Deserialize;

/// The catalogue of carton sizes and what the generators draw from it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartonConfig {
    /// Edge lengths (m) of the catalogue's cartons; each carton is one of them, turned so
    /// that any edge may point up.
    pub sizes: Vec<[f32; 3]>,
    /// Density range (kg/m^3): mass = density x volume, density ~ U(low, high).
    pub density: [f32; 2],
    /// Range of the free space left between neighbours along the wall (m).
    pub gap: [f32; 2],
    /// Largest random setback of a `mixed` carton's front face behind the wall's (m).
    pub setback: f32,
    /// Depth of a `mixed` wall behind its front (m): its cartons' largest depth.
    pub heap_depth: f32,
    /// The x range the `messy` heap lies in (m), front to back: where the arm reaches
    /// its cartons from the front and from the top.
    pub heap_x: [f32; 2],
    /// Largest yaw of a `messy` carton about the vertical (rad).
    pub max_yaw: f32,
    /// Largest tilt of a `messy` carton about its depth axis as it is dropped (rad).
    pub max_tilt: f32,
    /// Height above its support from which a `messy` carton is dropped (m).
    pub drop_height: f32,
    /// Probability of a white carton, then of a printed one; the rest are kraft.
    pub white: f32,
    /// See `white`.
    pub printed: f32,
    /// Probability of tape along the top seam.
    pub tape: f32,
    /// Probability of a shipping label on the front face.
    pub label: f32,
}

impl CartonConfig {
    /// The shortest carton edge allowed (m).
    pub const SMALLEST_EDGE: f32 = 0.08;

    /// Checks the catalogue: sizes of at least [`Self::SMALLEST_EDGE`], ordered ranges,
    /// probabilities in 0..1.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            !self.sizes.is_empty(),
            "cartons.sizes is empty: give at least one carton size [a, b, c] in metres"
        );
        for (i, size) in self.sizes.iter().enumerate() {
            for edge in size {
                let name = format!("cartons.sizes[{i}]");
                positive(&name, (*edge).into())?;
                ensure!(
                    *edge >= Self::SMALLEST_EDGE,
                    "{name} = {size:?}: every edge must be at least {} m (the suction cup's \
                     face and the generators' resolution)",
                    Self::SMALLEST_EDGE
                );
            }
        }
        range("cartons.density", self.density, true)?;
        range("cartons.gap", self.gap, false)?;
        non_negative("cartons.setback", self.setback.into())?;
        positive("cartons.heap_depth", self.heap_depth.into())?;
        ensure!(
            self.setback < self.heap_depth,
            "cartons.setback ({}) must be less than cartons.heap_depth ({})",
            self.setback,
            self.heap_depth
        );
        range("cartons.heap_x", self.heap_x, true)?;
        ensure!(
            self.heap_x[0] < self.heap_x[1],
            "cartons.heap_x = {:?}: the heap's front must lie before its back",
            self.heap_x
        );
        non_negative("cartons.max_yaw", self.max_yaw.into())?;
        non_negative("cartons.max_tilt", self.max_tilt.into())?;
        non_negative("cartons.drop_height", self.drop_height.into())?;
        for (name, p) in [
            ("cartons.white", self.white),
            ("cartons.printed", self.printed),
            ("cartons.tape", self.tape),
            ("cartons.label", self.label),
        ] {
            ensure!(
                (0.0..=1.0).contains(&p),
                "{name} must be a probability in 0..1, got {p}"
            );
        }
        ensure!(
            self.white + self.printed <= 1.0,
            "cartons.white + cartons.printed must be at most 1, got {}",
            self.white + self.printed
        );
        Ok(())
    }

    /// Whether some orientation of `size` fits a region `width` wide (along y), `height`
    /// high and `depth` deep (along x): where both generators can place it.
    pub fn fits(size: [f32; 3], width: f32, height: f32, depth: f32) -> bool {
        orientations(size)
            .iter()
            .any(|[w, h, d]| *w <= width && *h <= height && *d <= depth)
    }
}

/// The six ways to turn a box of edges `[a, b, c]` onto its faces, as (width along y,
/// height, depth along x).
pub fn orientations([a, b, c]: [f32; 3]) -> [[f32; 3]; 6] {
    [
        [a, b, c],
        [a, c, b],
        [b, a, c],
        [b, c, a],
        [c, a, b],
        [c, b, a],
    ]
}

fn range(name: &str, [low, high]: [f32; 2], strictly_positive: bool) -> Result<()> {
    if strictly_positive {
        positive(name, low.into())?;
    } else {
        non_negative(name, low.into())?;
    }
    ensure!(
        high.is_finite() && high >= low,
        "{name} must be [low, high] with low <= high, got [{low}, {high}]"
    );
    Ok(())
}
