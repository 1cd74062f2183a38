//! `unload scenes`: the scene census of each family over many held-out seeds, as JSON.

use anyhow::Result;
use std::io::Write;
use unload_sim::census::census;
use unload_sim::{EnvConfig, SceneFamily};

/// Arguments of `unload scenes`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene families to count (default: those that blend).
    #[arg(long, value_delimiter = ',', value_parser = super::scene_family())]
    pub scene: Vec<SceneFamily>,
    /// Held-out seeds 0..N of each family.
    #[arg(long, default_value_t = 1000)]
    pub seeds: usize,
}

/// Runs `unload scenes`: one JSON line per family on stdout, progress on stderr.
pub fn run(args: Args) -> Result<()> {
    let families = if args.scene.is_empty() {
        SceneFamily::blended()
    } else {
        args.scene
    };
    let config = EnvConfig::default();
    for family in families {
        let every = (args.seeds / 20).max(1);
        let result = census(&config, family, args.seeds, |i| {
            if (i + 1) % every == 0 || i + 1 == args.seeds {
                eprint!("\r{}: {}/{} scenes", family.name(), i + 1, args.seeds);
                std::io::stderr().flush().ok();
            }
        })?;
        eprintln!();
        println!("{}", serde_json::to_string(&result)?);
    }
    Ok(())
}
