//! Scene config: the parcel wall, the floor and the physics settings (`assets/scene.toml`).

use super::SceneFamily;
use super::cartons::CartonConfig;
use super::toml_file::toml_config;
use super::{finite, non_negative, positive};
use anyhow::{Result, ensure};
use serde::Deserialize;

/// The scene: wall layout, parcel properties, floor and physics.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneConfig {
    /// Which scene an episode starts from (default `paper`).
    #[serde(default)]
    pub family: SceneFamily,
    /// Where the parcels stand (`paper`), and the region the other families fill.
    pub wall: WallConfig,
    /// What each parcel of the `paper` wall is (friction and restitution: every carton's).
    pub parcel: ParcelConfig,
    /// The carton catalogue of the `mixed` and `messy` scenes (default: the embedded
    /// `assets/scene.toml`'s).
    #[serde(default = "embedded_cartons")]
    pub cartons: CartonConfig,
    /// The floor plane z = 0.
    pub floor: FloorConfig,
    /// Integration settings of the rigid-body world.
    pub physics: PhysicsConfig,
}

/// The wall: `rows` x `columns` parcels, one deep.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallConfig {
    /// Number of rows k (bottom to top).
    pub rows: usize,
    /// Number of columns j (towards -y).
    pub columns: usize,
    /// Centre of parcel (0, 0) before the noise offset.
    pub first_center: [f32; 3],
    /// Vertical distance between row centres.
    pub row_pitch: f32,
    /// Distance between column centres along -y.
    pub column_pitch: f32,
    /// Largest noise offset d (centre += (d, -d, d)), drawn once per episode.
    pub noise: f32,
}

/// A parcel: a cube.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParcelConfig {
    /// Edge length (m).
    pub edge: f32,
    /// Mass (kg).
    pub mass: f32,
    /// Coulomb friction coefficient.
    pub friction: f32,
    /// Restitution coefficient.
    pub restitution: f32,
    /// Base colour, 0..255 per channel, scaled by the shade.
    pub base_rgb: [f32; 3],
    /// Range of the per-parcel shade factor.
    pub shade: [f32; 2],
}

/// The floor plane.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorConfig {
    /// Coulomb friction coefficient.
    pub friction: f32,
}

/// Rigid-body integration settings (rapier).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Physics time step (s).
    pub dt: f32,
    /// Gravity along z (m/s^2, negative = down).
    pub gravity: f32,
    /// Constraint solver iterations per step.
    pub solver_iterations: usize,
    /// Natural frequency of contacts between moving bodies (Hz).
    pub contact_frequency: f32,
    /// Natural frequency of contacts with fixed bodies (Hz).
    pub static_contact_frequency: f32,
    /// Damping ratio of contacts.
    pub contact_damping_ratio: f32,
    /// Whether rapier may reuse the contacts of pairs that barely moved.
    pub contact_recycling: bool,
    /// Separation below which rapier creates (predictive) contacts (m).
    pub prediction_distance: f32,
    /// Soft continuous collision detection of the parcels: contacts are predicted along
    /// each parcel's motion of the coming step, up to this far (m), so a falling parcel is
    /// stopped at the surface instead of being pushed out after it penetrated; 0 = off.
    pub soft_ccd_prediction: f32,
    /// Time below the sleep speed after which a body sleeps (s).
    pub time_until_sleep: f32,
    /// Longest wait for the scene to come to rest after a decision (s).
    pub settle_timeout: f32,
}

toml_config!(SceneConfig, "scene config", "assets/scene.toml");

/// The lowest top of a messy heap, as a fraction of the wall region's.
pub const MESSY_LOWEST_TOP: f32 = 0.6;

fn embedded_cartons() -> CartonConfig {
    SceneConfig::default().cartons
}

impl SceneConfig {
    /// Checks the values are physically meaningful.
    pub fn validate(&self) -> Result<()> {
        let w = &self.wall;
        ensure!(
            w.rows > 0 && w.columns > 0,
            "wall.rows and wall.columns must be at least 1, got {} x {}",
            w.rows,
            w.columns
        );
        finite("wall.first_center", &w.first_center.map(f64::from))?;
        let p = &self.parcel;
        positive("parcel.edge", p.edge.into())?;
        positive("parcel.mass", p.mass.into())?;
        non_negative("parcel.friction", p.friction.into())?;
        non_negative("parcel.restitution", p.restitution.into())?;
        ensure!(
            w.row_pitch >= p.edge && w.column_pitch >= p.edge,
            "wall.row_pitch ({}) and wall.column_pitch ({}) must be at least parcel.edge ({}): \
             parcels would start inside each other",
            w.row_pitch,
            w.column_pitch,
            p.edge
        );
        non_negative("wall.noise", w.noise.into())?;
        ensure!(
            p.base_rgb.iter().all(|c| (0.0..=255.0).contains(c)),
            "parcel.base_rgb must be three values in 0..255, got {:?}",
            p.base_rgb
        );
        ensure!(
            p.shade[0] >= 0.0 && p.shade[0] <= p.shade[1] && p.shade[1].is_finite(),
            "parcel.shade must be [low, high] with 0 <= low <= high, got {:?}",
            p.shade
        );
        non_negative("floor.friction", self.floor.friction.into())?;
        if self.family != SceneFamily::PAPER {
            self.validate_cartons()?;
        }
        let ph = &self.physics;
        positive("physics.dt", ph.dt.into())?;
        ensure!(
            ph.dt <= 0.05,
            "physics.dt = {} s is too coarse for stable stacking: use at most 0.05",
            ph.dt
        );
        finite("physics.gravity", &[ph.gravity.into()])?;
        ensure!(
            ph.solver_iterations >= 1,
            "physics.solver_iterations must be at least 1"
        );
        positive("physics.contact_frequency", ph.contact_frequency.into())?;
        positive(
            "physics.static_contact_frequency",
            ph.static_contact_frequency.into(),
        )?;
        non_negative(
            "physics.contact_damping_ratio",
            ph.contact_damping_ratio.into(),
        )?;
        positive("physics.prediction_distance", ph.prediction_distance.into())?;
        non_negative("physics.soft_ccd_prediction", ph.soft_ccd_prediction.into())?;
        positive("physics.time_until_sleep", ph.time_until_sleep.into())?;
        positive("physics.settle_timeout", ph.settle_timeout.into())?;
        Ok(())
    }

    /// Number of parcels in the `paper` wall.
    pub fn parcel_count(&self) -> usize {
        self.wall.rows * self.wall.columns
    }

    /// Checks the catalogue against the region its scenes fill: every carton fits, in
    /// some orientation, the lowest heap, behind the largest setback, with a gap beside it.
    fn validate_cartons(&self) -> Result<()> {
        let c = &self.cartons;
        c.validate()?;
        let region = self.region();
        let width = region.y[1] - region.y[0];
        ensure!(
            c.gap[1] < width / 4.0,
            "cartons.gap = {:?}: the largest gap must be under a quarter of the wall's width \
             ({width:.3} m)",
            c.gap
        );
        let (height, depth) = (region.top * MESSY_LOWEST_TOP, c.heap_depth - c.setback);
        for (i, size) in c.sizes.iter().enumerate() {
            ensure!(
                CartonConfig::fits(*size, width - c.gap[1], height, depth),
                "cartons.sizes[{i}] = {size:?} fits the wall region ({:.3} m wide after \
                 cartons.gap, {height:.3} m high: the lowest messy heap, {depth:.3} m deep: \
                 cartons.heap_depth - cartons.setback) in no orientation",
                width - c.gap[1]
            );
        }
        Ok(())
    }

    /// The longest space diagonal of a parcel this family's scenes can hold (m).
    pub fn largest_diagonal(&self) -> f64 {
        let cube = f64::from(self.parcel.edge) * 3f64.sqrt();
        if self.family == SceneFamily::PAPER {
            return cube;
        }
        let diagonal = |s: &[f32; 3]| s.iter().map(|e| f64::from(*e).powi(2)).sum::<f64>().sqrt();
        self.cartons.sizes.iter().map(diagonal).fold(cube, f64::max)
    }

    /// The region the `paper` wall fills (before its noise offset), which the other
    /// families fill too.
    pub fn region(&self) -> WallRegion {
        let (w, h) = (&self.wall, self.parcel.edge / 2.0);
        let [x, y, z] = w.first_center;
        WallRegion {
            front: x - h,
            y: [y - w.column_pitch * (w.columns - 1) as f32 - h, y + h],
            top: z + w.row_pitch * (w.rows - 1) as f32 + h,
        }
    }
}

/// The box of the `paper` wall: from the floor to `top`, from `front` backwards.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallRegion {
    /// x of the wall's front face (m).
    pub front: f32,
    /// y range, right (low) to left (high) (m).
    pub y: [f32; 2],
    /// Height of the wall's top (m).
    pub top: f32,
}
