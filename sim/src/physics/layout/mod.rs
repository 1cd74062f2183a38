//! Where the parcels of one episode start, what they weigh and what they look like: one
//! generator per scene family, each drawing from the episode seed alone.

pub(crate) mod heap;
mod heightmap;
mod looks;
pub(crate) mod paper;
pub(crate) mod stacked;

use crate::camera::Look;
use crate::config::{SceneConfig, SceneFamily};
use crate::registry::families::Generator;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// The most parcels a generated scene holds (the catalogue's smallest cartons fill the
/// region with fewer).
pub const MAX_PARCELS: usize = 200;

/// One parcel of the initial scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ParcelSpawn {
    /// Creation index, in the order the generator placed the parcels (bottom first); the
    /// episode's "last created" tie-break among the top parcels uses it.
    pub id: u32,
    /// Centre in the world (m).
    pub center: [f32; 3],
    /// Body-to-world rotation, a unit quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    /// Half edge lengths along the body's axes (m).
    pub half_extents: [f32; 3],
    /// Mass (kg).
    pub mass: f32,
    /// Colour and markings.
    pub look: Look,
}

impl ParcelSpawn {
    /// An upright parcel (body axes along the world's).
    fn upright(id: usize, center: [f32; 3], size: [f32; 3], mass: f32, look: Look) -> Self {
        Self {
            id: id as u32,
            center,
            rotation: [0.0, 0.0, 0.0, 1.0],
            half_extents: size.map(|e| e / 2.0),
            mass,
            look,
        }
    }
}

/// The initial scene of one episode.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneLayout {
    /// The family it was generated as (for `blend`, the one drawn).
    pub family: SceneFamily,
    /// The parcels in creation order.
    pub parcels: Vec<ParcelSpawn>,
}

impl SceneLayout {
    /// The scene of `scene.family` drawn from `rng` (for `paper` exactly the draws of the
    /// task: the offset d, then one shade per parcel).
    pub fn generate(scene: &SceneConfig, rng: &mut ChaCha8Rng) -> Self {
        let family = match scene.family.def().generator {
            Generator::Blend => {
                let blended = SceneFamily::blended();
                blended[rng.random_range(0..blended.len())]
            }
            Generator::Parcels(_) => scene.family,
        };
        let parcels = match family.def().generator {
            Generator::Parcels(parcels) => parcels(scene, rng),
            // A blend draws only families that do not blend themselves.
            Generator::Blend => paper::wall(scene, rng),
        };
        Self { family, parcels }
    }
}
