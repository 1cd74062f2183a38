//! The registration points of the simulator: every scene family ([`families`]) and every
//! built-in policy ([`policies`]) comes from one list, and the command line, the help
//! text, the error messages, `blend` and the Python keywords are derived from it. An
//! extension (a test, another crate) registers its own at run time with
//! [`crate::SceneFamily::register`] and [`crate::PolicyKind::register`].

pub mod families;
pub mod policies;

use std::sync::RwLock;

/// What a registry holds: a thing with a unique name.
pub trait Entry: 'static {
    /// The name on the command line and in configs.
    fn name(&self) -> &'static str;
}

/// The registered definitions of one concept, built-ins first, then those registered
/// at run time (in the order they were).
pub struct Registry<T: Entry> {
    entries: RwLock<Vec<&'static T>>,
    builtin: &'static [&'static T],
    what: &'static str,
}

impl<T: Entry> Registry<T> {
    /// A registry of `builtin` entries of the concept `what` (for messages).
    pub const fn new(what: &'static str, builtin: &'static [&'static T]) -> Self {
        Self {
            entries: RwLock::new(Vec::new()),
            builtin,
            what,
        }
    }

    /// Every entry.
    pub fn all(&self) -> Vec<&'static T> {
        let added = self.entries.read().unwrap_or_else(|e| e.into_inner());
        self.builtin
            .iter()
            .copied()
            .chain(added.iter().copied())
            .collect()
    }

    /// Every entry's name, comma separated (for help and error texts).
    pub fn names(&self) -> String {
        let names: Vec<&str> = self.all().iter().map(|e| e.name()).collect();
        names.join(", ")
    }

    /// The entry called `name`, or an error that lists the names there are.
    pub fn find(&self, name: &str) -> anyhow::Result<&'static T> {
        self.all()
            .into_iter()
            .find(|e| e.name() == name)
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "unknown {} {:?}: use one of {}",
                    self.what,
                    unload_types::config_text::bounded(name),
                    self.names()
                )
            })
    }

    /// Adds `entry`, refused when `clash` finds it at odds with one already there (a
    /// name is always unique).
    pub fn register(
        &self,
        entry: &'static T,
        clash: impl Fn(&T, &T) -> Option<String>,
    ) -> anyhow::Result<()> {
        let mut added = self.entries.write().unwrap_or_else(|e| e.into_inner());
        for other in self.builtin.iter().chain(added.iter()) {
            anyhow::ensure!(
                other.name() != entry.name(),
                "a {} named {:?} is registered already",
                self.what,
                entry.name()
            );
            if let Some(why) = clash(other, entry) {
                anyhow::bail!("cannot register {} {:?}: {why}", self.what, entry.name());
            }
        }
        added.push(entry);
        Ok(())
    }
}

/// Gives `$handle`, a `Copy` tuple struct of one `&'static` definition, what every handle of a
/// registry has: equality, hashing and `Debug` by the name, and `FromStr` through
/// `$registry`.
macro_rules! named_handle {
    ($handle:ident, $registry:ident) => {
        impl PartialEq for $handle {
            fn eq(&self, other: &Self) -> bool {
                self.0.name == other.0.name
            }
        }

        impl Eq for $handle {}

        impl std::hash::Hash for $handle {
            fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
                self.0.name.hash(state);
            }
        }

        impl std::fmt::Debug for $handle {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.0.name)
            }
        }

        impl std::str::FromStr for $handle {
            type Err = anyhow::Error;

            fn from_str(s: &str) -> anyhow::Result<Self> {
                $registry.find(s).map(Self)
            }
        }
    };
}

pub(crate) use named_handle;
