//! One module per subcommand; each exposes `Args` (clap) and `run(Args)`. `role` holds
//! what the process roles share, `link` how a Zenoh link is secured.

pub mod ablation;
pub mod actor;
pub mod bridge;
pub mod certs;
pub mod eval;
pub mod generalize;
pub mod learner;
pub mod link;
pub mod replay;
pub mod replay_actor;
pub mod replay_learner;
pub mod role;
pub mod scenes;
pub mod sim;
pub mod soak;
pub mod train;

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser, ValueParser};
use unload_sim::{Approach, PickAim, PolicyKind, SceneFamily};

/// `--scene`: the registered scene families, each with its line of help.
pub fn scene_family() -> ValueParser {
    let values = SceneFamily::all()
        .into_iter()
        .map(|f| PossibleValue::new(f.name()).help(f.def().about));
    ValueParser::new(PossibleValuesParser::new(values).try_map(|s| s.parse::<SceneFamily>()))
}

/// `--approaches`: the approaches, each with its line of help.
pub fn approach() -> ValueParser {
    let values = Approach::ALL
        .into_iter()
        .map(|a| PossibleValue::new(a.name()).help(a.about()));
    ValueParser::new(PossibleValuesParser::new(values).try_map(|s| s.parse::<Approach>()))
}

/// `--aim`: the pick aims, each with its line of help.
pub fn pick_aim() -> ValueParser {
    let values = PickAim::ALL
        .into_iter()
        .map(|a| PossibleValue::new(a.name()).help(a.about()));
    ValueParser::new(PossibleValuesParser::new(values).try_map(|s| s.parse::<PickAim>()))
}

/// `--policy`: the registered policies, each with its line of help.
pub fn policy_kind() -> ValueParser {
    let values = PolicyKind::all()
        .into_iter()
        .map(|k| PossibleValue::new(k.name()).help(k.def().about));
    ValueParser::new(PossibleValuesParser::new(values).try_map(|s| s.parse::<PolicyKind>()))
}

/// `--preset`: the built-in training presets, each with its line of help.
pub fn preset() -> PossibleValuesParser {
    let presets = unload_launcher::training_config::PRESETS.iter();
    PossibleValuesParser::new(presets.map(|p| PossibleValue::new(p.name).help(p.about)))
}
