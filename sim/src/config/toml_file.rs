//! Reading a config type from TOML: parse, then validate, naming the source in errors.

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;
use std::path::Path;

/// Parses `text` (named `source` in errors) as a `T` and checks it with `validate`.
pub(super) fn parse_valid<T: DeserializeOwned>(
    text: &str,
    source: &str,
    validate: impl FnOnce(&T) -> Result<()>,
) -> Result<T> {
    let config: T = toml::from_str(text).map_err(|e| {
        anyhow::anyhow!(
            "{source} is not a valid config file: {}",
            unload_types::config_text::bounded(&e.to_string())
        )
    })?;
    validate(&config)?;
    Ok(config)
}

/// Reads the TOML file at `path`, parses it as a `T` and checks it with `validate`; every
/// error names the file.
pub(super) fn load_valid<T: DeserializeOwned>(
    path: &Path,
    validate: impl FnOnce(&T) -> Result<()>,
) -> Result<T> {
    let shown = path.display();
    let text = unload_types::config_text::read_config_text(path, "config file")?;
    parse_valid(&text, &shown.to_string(), |config| {
        validate(config).with_context(|| format!("in {shown}"))
    })
}

/// Gives a config type with a `validate(&self) -> Result<()>` method its `Default` (the
/// embedded asset, which must be valid), `from_toml_str` and `load`, all validated.
///
/// `toml_config!(Type, "scene config", "assets/scene.toml")`: the name is what errors
/// and docs call it, the asset path is relative to the workspace root.
macro_rules! toml_config {
    ($ty:ident, $name:literal, $asset:literal) => {
        impl Default for $ty {
            fn default() -> Self {
                Self::from_toml_str(include_str!(concat!("../../../", $asset))).expect(concat!(
                    "the embedded ",
                    $asset,
                    " is valid"
                ))
            }
        }

        impl $ty {
            #[doc = concat!("Parses and validates a ", $name, ".")]
            pub fn from_toml_str(text: &str) -> anyhow::Result<Self> {
                $crate::config::toml_file::parse_valid(text, $name, Self::validate)
            }

            #[doc = concat!("Loads and validates the ", $name, " at `path`.")]
            pub fn load(path: &std::path::Path) -> anyhow::Result<Self> {
                $crate::config::toml_file::load_valid(path, Self::validate)
            }
        }
    };
}

pub(super) use toml_config;
