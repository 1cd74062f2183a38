//! The pick aims: where on the chosen face the observation-only policies put the tool.
//! One list, [`PickAim::ALL`], gives the config names, the help text and the errors.

use anyhow::{Result, bail};
use serde::{Deserialize, Deserializer, Serialize};

/// How an action's pixel is moved on its face before the reach check takes it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PickAim {
    /// The action's own pixel (the paper's).
    #[default]
    None,
    /// The pixel within a few of the action's where the observation shows most cups
    /// sealing ([`crate::env::SealAim`]).
    Seal,
    /// The pixel nearest the centre of the face the observation shows at the action's
    /// pixel ([`crate::env::face_centre`]).
    FaceCentre,
}

impl PickAim {
    /// Every aim.
    pub const ALL: [Self; 3] = [Self::None, Self::Seal, Self::FaceCentre];

    /// The name in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Seal => "seal",
            Self::FaceCentre => "face_centre",
        }
    }

    /// One line of help.
    pub fn about(self) -> &'static str {
        match self {
            Self::None => "the action's own pixel (the paper's)",
            Self::Seal => "the pixel within 4 on the same face where most cups look sealed",
            Self::FaceCentre => "the pixel nearest the centre of the face seen at the action",
        }
    }

    /// The names of every aim, comma-separated.
    pub fn names() -> String {
        Self::ALL.map(Self::name).join(", ")
    }
}

impl<'de> Deserialize<'de> for PickAim {
    /// A name of [`PickAim::ALL`]; or the boolean of the earlier key `seal_aim` (true: the
    /// seal aim), so that the configs and checkpoints of earlier runs still load.
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Written {
            Name(String),
            SealAim(bool),
        }
        match Written::deserialize(deserializer)? {
            Written::Name(name) => name.parse().map_err(serde::de::Error::custom),
            Written::SealAim(on) => Ok(if on { Self::Seal } else { Self::None }),
        }
    }
}

impl std::fmt::Display for PickAim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PickAim {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self> {
        match Self::ALL.into_iter().find(|a| a.name() == s) {
            Some(aim) => Ok(aim),
            None => bail!("unknown aim {s:?}: use one of {}", Self::names()),
        }
    }
}
