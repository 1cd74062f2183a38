//! The scene families: one list ([`BUILTIN`]), each family declared once with its name,
//! its stable id (which fixes its held-out seeds), its tool and its generator.
//!
//! To add a family, write its generator and add one [`FamilyDef`] here (see
//! docs/CONTRIBUTING.md); an extension outside this crate calls
//! [`SceneFamily::register`] instead.

use rand_chacha::ChaCha8Rng;

use super::{Entry, Registry};
use crate::config::SceneConfig;
use crate::physics::ParcelSpawn;
use crate::physics::layout::{heap, paper, stacked};

/// How a family draws an episode's initial scene.
#[derive(Clone, Copy)]
pub enum Generator {
    /// The parcels, from the scene config and the episode's generator.
    Parcels(fn(&SceneConfig, &mut ChaCha8Rng) -> Vec<ParcelSpawn>),
    /// One of the families that blend ([`FamilyDef::blends`]), drawn from the episode's
    /// generator, then its scene.
    Blend,
}

/// A scene family, declared once.
pub struct FamilyDef {
    /// The name in configs, on the command line and in Python.
    pub name: &'static str,
    /// Its stable id, below 128: bits 56..62 of its held-out seeds
    /// ([`crate::seeds::held_out`]; bit 63 marks a seed held out). A new family takes a
    /// new id; an id is never reused or changed, so evaluation seeds stay comparable
    /// across versions.
    pub seed_id: u64,
    /// One line for the help text.
    pub about: &'static str,
    /// Unloaded with the paper's single cup (`[tool.cup]`) rather than the pad
    /// (`[tool.pad]`).
    pub paper_cup: bool,
    /// Whether `blend` draws it. (A new family that blends changes which family every
    /// `blend` episode draws, held-out ones included.)
    pub blends: bool,
    /// How its scenes are drawn.
    pub generator: Generator,
}

impl Entry for FamilyDef {
    fn name(&self) -> &'static str {
        self.name
    }
}

static PAPER: FamilyDef = FamilyDef {
    name: "paper",
    seed_id: 0,
    about: "the paper's wall: 7 x 6 equal cubes on a grid, shifted by < 1 cm per episode",
    paper_cup: true,
    blends: true,
    generator: Generator::Parcels(paper::wall),
};

static MIXED: FamilyDef = FamilyDef {
    name: "mixed",
    seed_id: 1,
    about: "mixed cartons from the catalogue stacked into one wall: uneven rows, gaps and overhangs",
    paper_cup: false,
    blends: true,
    generator: Generator::Parcels(stacked::wall),
};

static MESSY: FamilyDef = FamilyDef {
    name: "messy",
    seed_id: 2,
    about: "mixed cartons heaped at least two deep with random yaw: they lean, turn and lie on each other",
    paper_cup: false,
    blends: true,
    generator: Generator::Parcels(heap::heap),
};

static BLEND: FamilyDef = FamilyDef {
    name: "blend",
    seed_id: 3,
    about: "each episode one of the families that blend, drawn from its seed",
    paper_cup: false,
    blends: false,
    generator: Generator::Blend,
};

/// Every built-in family, in the order help texts list them.
pub static BUILTIN: [&FamilyDef; 4] = [&PAPER, &MIXED, &MESSY, &BLEND];

static FAMILIES: Registry<FamilyDef> = Registry::new("scene family", &BUILTIN);

/// Which scene an episode starts from. Each is generated from the episode seed alone.
/// Compared, hashed and written by name.
#[derive(Clone, Copy)]
pub struct SceneFamily(&'static FamilyDef);

impl SceneFamily {
    /// `paper`.
    pub const PAPER: Self = Self(&PAPER);
    /// `mixed`.
    pub const MIXED: Self = Self(&MIXED);
    /// `messy`.
    pub const MESSY: Self = Self(&MESSY);
    /// `blend`.
    pub const BLEND: Self = Self(&BLEND);

    /// Every family: the built-ins, then those registered.
    pub fn all() -> Vec<Self> {
        FAMILIES.all().into_iter().map(Self).collect()
    }

    /// Every family's name, comma separated.
    pub fn names() -> String {
        FAMILIES.names()
    }

    /// Adds `def` to the families of this process (refused if its name or seed id is
    /// taken, its seed id is 128 or more, or it blends a blend); from then on it is found
    /// by name in configs, drawn by `blend` if it blends, and evaluated on its own
    /// held-out seeds. Only in this process: the roles of a multi-process run find only
    /// the families they register themselves.
    pub fn register(def: &'static FamilyDef) -> anyhow::Result<Self> {
        anyhow::ensure!(
            def.seed_id < 128,
            "cannot register scene family {:?}: seed id {} is not below 128",
            def.name,
            def.seed_id
        );
        anyhow::ensure!(
            !(def.blends && matches!(def.generator, Generator::Blend)),
            "cannot register scene family {:?}: a blend cannot blend into another",
            def.name
        );
        FAMILIES.register(def, |other, new| {
            (other.seed_id == new.seed_id)
                .then(|| format!("seed id {} is {:?}'s", new.seed_id, other.name))
        })?;
        Ok(Self(def))
    }

    /// The families a `blend` episode draws from, in the order of its draw.
    pub fn blended() -> Vec<Self> {
        Self::all().into_iter().filter(|f| f.0.blends).collect()
    }

    /// The family's stable id ([`FamilyDef::seed_id`]).
    pub fn seed_id(self) -> u64 {
        self.0.seed_id
    }

    /// The name in configs and on the command line.
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// Its declaration.
    pub fn def(self) -> &'static FamilyDef {
        self.0
    }

    /// Whether the family is unloaded with the paper's single cup (`[tool.cup]`); the
    /// others use the array pad (`[tool.pad]`).
    pub fn uses_paper_cup(self) -> bool {
        self.0.paper_cup
    }
}

impl Default for SceneFamily {
    fn default() -> Self {
        Self::PAPER
    }
}

super::named_handle!(SceneFamily, FAMILIES);

impl serde::Serialize for SceneFamily {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.0.name)
    }
}

impl<'de> serde::Deserialize<'de> for SceneFamily {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let name = String::deserialize(deserializer)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}
