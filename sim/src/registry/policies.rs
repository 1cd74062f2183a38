//! The built-in policies: one list ([`BUILTIN`]), each declared once with its name and
//! how it is built. To add one, implement [`Policy`] in `sim/src/policy/` and add one
//! [`PolicyDef`] here (see docs/CONTRIBUTING.md); an extension outside this crate calls
//! [`PolicyKind::register`] instead.

use super::{Entry, Registry};
use crate::config::EpisodeConfig;
use crate::policy::{
    HeuristicPolicy, Policy, RandomPolicy, SafeRandomPolicy, ScriptedPolicy, SearchOracle,
};

/// A policy, declared once.
pub struct PolicyDef {
    /// The name on the command line and in Python.
    pub name: &'static str,
    /// What it sees, for help texts.
    pub about: &'static str,
    /// How tables and plots name it (`unload generalize`).
    pub label: &'static str,
    /// It searches copies of the simulator ([`Policy::act_in`]), so it needs the
    /// simulator itself, not only its observations (Python cannot give it that).
    pub needs_simulator: bool,
    /// A policy of this kind for episodes of `episode` (its approaches and the scripted
    /// policy's settings); a random one draws from `seed`.
    pub build: fn(seed: u64, episode: &EpisodeConfig) -> Box<dyn Policy + Send>,
}

impl Entry for PolicyDef {
    fn name(&self) -> &'static str {
        self.name
    }
}

static SCRIPTED: PolicyDef = PolicyDef {
    name: "scripted",
    about: "privileged: the highest front face in W_I, from the ground-truth segmentation",
    label: "scripted (privileged)",
    needs_simulator: false,
    build: |_, episode| Box::new(ScriptedPolicy::for_episode(episode)),
};

static HEURISTIC: PolicyDef = PolicyDef {
    name: "heuristic",
    about: "the observation only: the highest flat face in W_I, by the approach that fits it",
    label: "heuristic",
    needs_simulator: false,
    build: |_, episode| Box::new(HeuristicPolicy::new(&episode.approaches)),
};

static ORACLE: PolicyDef = PolicyDef {
    name: "oracle",
    about: "privileged: tries candidate picks on copies of the simulator",
    label: "oracle (privileged search)",
    needs_simulator: true,
    build: |_, episode| Box::new(SearchOracle::new(episode.scripted.clone())),
};

static RANDOM: PolicyDef = PolicyDef {
    name: "random",
    about: "a uniform pixel of the image, on a uniform approach",
    label: "random",
    needs_simulator: false,
    build: |seed, episode| Box::new(RandomPolicy::over(seed, episode.approaches.len())),
};

static RANDOM_SAFE: PolicyDef = PolicyDef {
    name: "random-safe",
    about: "a uniform pixel inside W_I, on a uniform approach",
    label: "random in W_I",
    needs_simulator: false,
    build: |seed, episode| Box::new(SafeRandomPolicy::over(seed, episode.approaches.len())),
};

/// Every built-in policy, in the order help texts list them.
pub static BUILTIN: [&PolicyDef; 5] = [&SCRIPTED, &HEURISTIC, &ORACLE, &RANDOM, &RANDOM_SAFE];

static POLICIES: Registry<PolicyDef> = Registry::new("policy", &BUILTIN);

/// A policy by name. Compared by name.
#[derive(Clone, Copy)]
pub struct PolicyKind(&'static PolicyDef);

impl PolicyKind {
    /// `scripted`.
    pub const SCRIPTED: Self = Self(&SCRIPTED);
    /// `heuristic`.
    pub const HEURISTIC: Self = Self(&HEURISTIC);
    /// `oracle`.
    pub const ORACLE: Self = Self(&ORACLE);
    /// `random`.
    pub const RANDOM: Self = Self(&RANDOM);
    /// `random-safe`.
    pub const RANDOM_SAFE: Self = Self(&RANDOM_SAFE);

    /// Every policy: the built-ins, then those registered.
    pub fn all() -> Vec<Self> {
        POLICIES.all().into_iter().map(Self).collect()
    }

    /// Adds `def` to the policies (refused if its name is taken); from then on it is
    /// found by name.
    pub fn register(def: &'static PolicyDef) -> anyhow::Result<Self> {
        POLICIES.register(def, |_, _| None)?;
        Ok(Self(def))
    }

    /// A policy of this kind for episodes of `episode`; the random ones draw from `seed`.
    pub fn build(self, seed: u64, episode: &EpisodeConfig) -> Box<dyn Policy + Send> {
        (self.0.build)(seed, episode)
    }

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// Its declaration.
    pub fn def(self) -> &'static PolicyDef {
        self.0
    }
}

super::named_handle!(PolicyKind, POLICIES);
