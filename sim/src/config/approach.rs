//! The approaches: the direction the tool comes in along, chosen with each pick. One
//! list, [`Approach::ALL`], gives the config names, the help text and the errors.

use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};

/// How the tool comes to the pick point and leaves with the parcel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Approach {
    /// The paper's: the tool axis along the wall's normal (+x), pulled straight back.
    Front,
    /// The pad pointing down onto an upward face, lifted straight up.
    Top,
    /// Along the surface normal estimated from the observation's points at the pixel
    /// (the paper's future work), pulled back along it.
    Normal,
}

// The replay and the networks bound an action's channel by this count.
const _: () = assert!(Approach::ALL.len() == unload_types::MAX_CHANNELS);

impl Approach {
    /// Every approach, in channel order of a config that lists them all.
    pub const ALL: [Self; 3] = [Self::Front, Self::Top, Self::Normal];

    /// The name in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Front => "front",
            Self::Top => "top",
            Self::Normal => "normal",
        }
    }

    /// One line of help.
    pub fn about(self) -> &'static str {
        match self {
            Self::Front => "tool axis orthogonal to the wall, pulled straight back (the paper's)",
            Self::Top => "pad pointing down onto an upward face, lifted straight up",
            Self::Normal => "along the surface normal the depth image gives at the pixel",
        }
    }

    /// The names of every approach, comma-separated.
    pub fn names() -> String {
        Self::ALL.map(Self::name).join(", ")
    }
}

impl std::fmt::Display for Approach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Approach {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self> {
        match Self::ALL.into_iter().find(|a| a.name() == s) {
            Some(approach) => Ok(approach),
            None => bail!("unknown approach {s:?}: use one of {}", Self::names()),
        }
    }
}

/// Fails unless `approaches` (the config key `key`) lists at least one approach, each
/// once.
pub fn check_approaches(key: &str, approaches: &[Approach]) -> Result<()> {
    if approaches.is_empty() {
        bail!(
            "{key} is empty: list at least one approach of {} (the paper's is [\"front\"])",
            Approach::names()
        );
    }
    for (i, a) in approaches.iter().enumerate() {
        if approaches[..i].contains(a) {
            bail!(
                "{key} lists {a:?} twice: each approach is one channel of the Q-map, list it once"
            );
        }
    }
    Ok(())
}

/// Parses a comma-separated list of approach names (`front,top`).
pub fn parse_approaches(text: &str) -> Result<Vec<Approach>> {
    let approaches = text
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<Vec<Approach>>>()?;
    check_approaches("the approach list", &approaches)?;
    Ok(approaches)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_and_bad_lists_say_what_to_do() {
        for a in Approach::ALL {
            assert_eq!(a.name().parse::<Approach>().unwrap(), a);
        }
        assert_eq!(
            parse_approaches("front, top").unwrap(),
            vec![Approach::Front, Approach::Top]
        );
        let unknown = parse_approaches("front,side").unwrap_err().to_string();
        assert!(unknown.contains("\"side\"") && unknown.contains("front, top, normal"));
        let twice = parse_approaches("top,top").unwrap_err().to_string();
        assert!(twice.contains("twice"), "{twice}");
        let empty = check_approaches("episode.approaches", &[])
            .unwrap_err()
            .to_string();
        assert!(empty.contains("episode.approaches is empty"), "{empty}");
    }
}
