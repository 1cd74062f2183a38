//! `unload sim`: run simulator episodes with a built-in policy or a recorded action list.

use anyhow::{Context, Result, bail, ensure};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;
use unload_sim::config::check_approaches;
use unload_sim::episode_recorder::EpisodeRecorder;
use unload_sim::rollout::run_episode;
use unload_sim::{
    Action, Approach, EnvConfig, EpisodeSummary, OBS_SIDE, PickAim, PolicyKind, RewardKind,
    SceneFamily, StepResult, UnloadEnv,
};

/// Arguments of `unload sim`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Policy choosing the pixels.
    #[arg(long, default_value = "scripted", value_parser = super::policy_kind())]
    pub policy: PolicyKind,
    /// Number of episodes; episode e uses seed S + e (for the wall and the policy).
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Seed of the first episode.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print one JSON object per line instead of text.
    #[arg(long)]
    pub json: bool,
    /// Play a recorded action list: a JSON array of [u, v] pixel pairs (u = column,
    /// v = row of the 64 x 64 image) on the first approach, or [u, v, "approach"], one
    /// per decision of one episode.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["policy", "episodes"])]
    pub actions: Option<PathBuf>,
    /// Write every observation and the first full frame as PNG, each pick with the cups
    /// that sealed (`episodeNNN_pickTTT_APPROACH.png`), and each episode as a GIF.
    #[arg(long, value_name = "DIR")]
    pub save_frames: Option<PathBuf>,
    /// Write the reachability map of each episode's initial wall as
    /// DIR/reach_seed{S}.png (pickable from yellow, one cup seals, to green, all do;
    /// purple: no cup seals; red not pickable, orange: a link below the floor) and print
    /// its counts, instead of running the episodes.
    #[arg(long, value_name = "DIR", conflicts_with = "actions")]
    pub reach_map: Option<PathBuf>,
    /// Reward of a successful pick: binary (R_b = 1), vertical (R_v = 1 + 2 z_pick) or
    /// parcel_centre (R_c = 1 + 2 z of the picked parcel's centre); default: the one in
    /// assets/episode.toml.
    #[arg(long)]
    pub reward: Option<RewardKind>,
    /// Scene family (default: the one in assets/scene.toml).
    #[arg(long, value_parser = super::scene_family())]
    pub scene: Option<SceneFamily>,
    /// Approaches an action chooses from, comma-separated, in channel order (default:
    /// the list in assets/episode.toml).
    #[arg(long, value_delimiter = ',', value_parser = super::approach())]
    pub approaches: Option<Vec<Approach>>,
    /// The heuristic checks each action against the arm's reach and passes over those
    /// the arm cannot reach (default: `reach_check` in assets/episode.toml).
    #[arg(long)]
    pub reach_check: bool,
    /// With the reach check on: where on its face the heuristic aims each action
    /// (default: `aim` in assets/episode.toml).
    #[arg(long, value_parser = super::pick_aim())]
    pub aim: Option<PickAim>,
    /// The mask also leaves out the faces where picks failed until one succeeds (default:
    /// `mask_failed` in assets/episode.toml).
    #[arg(long)]
    pub mask_failed: bool,
    /// With the reach check on: it also refuses an approach that does not fit the
    /// surface at the pixel (default: `fit_approach` in assets/episode.toml).
    #[arg(long)]
    pub fit_approach: bool,
    /// `random-safe` draws among face centres only, not all of W_I (default:
    /// `mask_centres` in assets/episode.toml; the other policies keep their candidates).
    #[arg(long)]
    pub mask_centres: bool,
}

/// Runs `unload sim`.
pub fn run(args: Args) -> Result<()> {
    let mut config = EnvConfig::default();
    if let Some(family) = args.scene {
        config = config.with_scene(family);
    }
    if let Some(reward) = args.reward {
        config = config.with_reward(reward);
    }
    if let Some(approaches) = &args.approaches {
        check_approaches("--approaches", approaches)?;
        config = config.with_approaches(approaches.clone());
    }
    if args.reach_check {
        config = config.with_reach_check(true);
    }
    if args.mask_failed {
        config = config.with_mask_failed(true);
    }
    if args.fit_approach {
        config = config.with_fit_approach(true);
    }
    if args.mask_centres {
        config = config.with_mask_centres(true);
    }
    if let Some(aim) = args.aim {
        config = config.with_aim(aim);
    }
    if let Some(dir) = &args.save_frames {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the frames directory {}", dir.display()))?;
    }
    let mut env = UnloadEnv::new(config.clone())?;
    if let Some(path) = &args.actions {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the action file {}", path.display()))?;
        let actions = parse_actions(&text, &config.episode.approaches)
            .with_context(|| format!("in the action file {}", path.display()))?;
        return play_actions(&mut env, &actions, &args);
    }
    ensure!(args.episodes >= 1, "--episodes must be at least 1");
    if let Some(dir) = &args.reach_map {
        return reach_maps(&mut env, dir, &args);
    }
    let kind = args.policy;
    for episode in 0..args.episodes {
        let seed = args.seed + episode as u64;
        let mut policy = kind.build(seed, &config.episode);
        let mut recorder = EpisodeRecorder::new(args.save_frames.as_deref(), episode);
        let start = Instant::now();
        let summary = run_episode(&mut env, policy.as_mut(), seed, |env, _| {
            recorder.record(env)
        })?;
        recorder.finish()?;
        print_summary(
            episode,
            &summary,
            start.elapsed().as_secs_f64(),
            &args,
            kind.name(),
        );
    }
    Ok(())
}

/// Writes the reachability maps of the initial walls of the episodes' seeds.
fn reach_maps(env: &mut UnloadEnv, dir: &std::path::Path, args: &Args) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the map directory {}", dir.display()))?;
    for seed in args.seed..args.seed + args.episodes as u64 {
        env.reset(seed);
        let map = env.reach_map()?;
        map.save_png(&dir.join(format!("reach_seed{seed}.png")))?;
        let (faces, pickable, reasons) = map.counts();
        let (sealing, all_cups) = map.sealing();
        if args.json {
            let line = json!({"seed": seed, "face_pixels": faces, "pickable": pickable,
                              "sealing": sealing, "all_cups_sealing": all_cups,
                              "cups": map.cups, "unpickable": reasons});
            println!("{line}");
        } else {
            println!(
                "seed {seed}: {pickable} of {faces} front-face pixels pickable; at {sealing} \
                 of them a cup seals, at {all_cups} all {} do",
                map.cups
            );
            for (why, n) in reasons {
                println!("  {n:4}  {why}");
            }
        }
    }
    Ok(())
}

/// Plays `actions` as one episode, printing every step and the summary.
fn play_actions(env: &mut UnloadEnv, actions: &[Action], args: &Args) -> Result<()> {
    let start = Instant::now();
    let mut recorder = EpisodeRecorder::new(args.save_frames.as_deref(), 0);
    env.reset(args.seed);
    recorder.record(env)?;
    for (i, &action) in actions.iter().enumerate() {
        if env.is_done() {
            bail!(
                "the episode ended after {i} decisions but the action file has {} actions: \
                 remove the extra ones",
                actions.len()
            );
        }
        let result = env.step(action)?;
        recorder.record(env)?;
        print_step(&result, args.json);
    }
    recorder.finish()?;
    if !env.is_done() {
        bail!(
            "too few actions: after all {} the episode is not over (t = {}, {} parcels \
             remain); add actions",
            actions.len(),
            env.t(),
            env.scene().map_or(0, |s| s.parcels().len())
        );
    }
    print_summary(
        0,
        env.summary(),
        start.elapsed().as_secs_f64(),
        args,
        "actions",
    );
    Ok(())
}

/// Parses a JSON array of [u, v] pairs (the first approach) or [u, v, "approach"]
/// triples, the approach one of `approaches`; errors name the action's index and line.
fn parse_actions(text: &str, approaches: &[Approach]) -> Result<Vec<Action>> {
    let values: Vec<Value> = serde_json::from_str(text).context(
        "expected a JSON array of [u, v] pixel pairs or [u, v, \"approach\"] triples, e.g. \
         [[31, 5], [40, 6, \"top\"]]",
    )?;
    let lines = element_lines(text);
    let max = OBS_SIDE - 1;
    values
        .iter()
        .enumerate()
        .map(|(i, value)| {
            let line = lines.get(i).copied().unwrap_or(0);
            let parts = value.as_array().filter(|a| a.len() == 2 || a.len() == 3);
            let pixel = parts.and_then(|a| Some((a[0].as_u64()?, a[1].as_u64()?)));
            let Some((u, v)) = pixel.filter(|&(u, v)| u as usize <= max && v as usize <= max)
            else {
                bail!(
                    "action {i} (line {line}): expected [u, v] or [u, v, \"approach\"] with \
                     integers 0..={max}, got {value}"
                );
            };
            let channel = match parts.and_then(|a| a.get(2)) {
                None => 0,
                Some(name) => {
                    let approach: Approach = name
                        .as_str()
                        .with_context(|| {
                            format!(
                                "action {i} (line {line}): the approach must be a name, got {name}"
                            )
                        })?
                        .parse()
                        .with_context(|| format!("action {i} (line {line})"))?;
                    approaches
                        .iter()
                        .position(|&a| a == approach)
                        .with_context(|| {
                            format!(
                                "action {i} (line {line}): approach {approach} is not among this \
                             episode's {approaches:?}: add it with --approaches"
                            )
                        })?
                }
            };
            Ok(Action::at(channel, v as usize * OBS_SIDE + u as usize))
        })
        .collect()
}

/// The line on which each element of the top-level JSON array starts.
fn element_lines(text: &str) -> Vec<usize> {
    let (mut line, mut depth, mut in_string, mut escaped) = (1, 0usize, false, false);
    let mut expecting = false;
    let mut lines = Vec::new();
    for c in text.chars() {
        if in_string {
            match (escaped, c) {
                (true, _) => escaped = false,
                (false, '\\') => escaped = true,
                (false, '"') => in_string = false,
                _ => {}
            }
        }
        if c == '\n' {
            line += 1;
            continue;
        }
        if in_string || c.is_whitespace() {
            continue;
        }
        if depth == 1 && expecting && c != ']' {
            lines.push(line);
            expecting = false;
        }
        match c {
            '"' => in_string = true,
            '[' | '{' => {
                depth += 1;
                if depth == 1 {
                    expecting = true;
                }
            }
            ']' | '}' => depth = depth.saturating_sub(1),
            ',' if depth == 1 => expecting = true,
            _ => {}
        }
    }
    lines
}

fn print_step(result: &StepResult, as_json: bool) {
    let i = &result.info;
    if as_json {
        let line = json!({
            "t": i.t,
            "action": [json!(i.action.u), json!(i.action.v), json!(i.approach.name())],
            "pick_point": i.pick_point,
            "in_workspace": i.in_workspace,
            "success": i.success,
            "reward": i.reward,
            "removed": i.removed,
            "remaining": i.remaining,
            "disturbed": i.disturbed,
            "fallen_out": i.fallen_out,
            "failure": i.failure,
            "grasped_other": i.grasped_other,
            "arm_contacts": i.arm_contacts,
            "arm_below_floor": i.arm_below_floor,
        });
        println!("{line}");
    } else {
        println!(
            "t {:2}  pixel ({:2}, {:2}) {}  p = ({:.3}, {:.3}, {:.3})  {}  reward {:.3}  \
             removed {}  remaining {}  disturbed {}  fallen {}{}",
            i.t,
            i.action.u,
            i.action.v,
            i.approach,
            i.pick_point[0],
            i.pick_point[1],
            i.pick_point[2],
            if !i.in_workspace {
                "outside W_I"
            } else if i.success {
                "picked"
            } else {
                "failed"
            },
            i.reward,
            i.removed,
            i.remaining,
            i.disturbed,
            i.fallen_out,
            i.failure
                .as_ref()
                .map(|f| format!("  ({f})"))
                .unwrap_or_default()
        );
    }
}

fn print_summary(episode: usize, s: &EpisodeSummary, wall_s: f64, args: &Args, policy: &str) {
    let rate = s.steps as f64 / wall_s.max(f64::MIN_POSITIVE);
    if args.json {
        let mut line = serde_json::to_value(s).expect("a summary serializes");
        line["episode"] = json!(episode);
        line["policy"] = json!(policy);
        line["wall_s"] = json!(wall_s);
        line["decisions_per_s"] = json!(rate);
        println!("{line}");
    } else {
        println!(
            "episode {episode} (seed {}, {}, {policy}): {} of {} picked, {} outside W_I, {} fallen, \
             {} disturbed, {} decisions, return {:.3}, {wall_s:.2} s ({rate:.0} decisions/s)",
            s.seed,
            s.family.name(),
            s.picks,
            s.parcels,
            s.out_of_workspace,
            s.fallen,
            s.disturbed,
            s.steps,
            s.episode_return
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_files_parse_and_bad_ones_name_the_line() {
        let ok = parse_actions("[\n  [1, 2],\n  [63, 0]\n]", FRONT).unwrap();
        assert_eq!(ok, vec![Action::at(0, 2 * 64 + 1), Action::at(0, 63)]);
        let err = parse_actions("[\n  [1, 2],\n  [64, 0]\n]", FRONT)
            .unwrap_err()
            .to_string();
        assert!(err.contains("action 1") && err.contains("line 3"), "{err}");
        let err = parse_actions("[[1, 2], [3]]", FRONT)
            .unwrap_err()
            .to_string();
        assert!(err.contains("action 1") && err.contains("line 1"), "{err}");
        let err = format!(
            "{:#}",
            parse_actions("[[1, 2],\n [3, 4]", FRONT).unwrap_err()
        );
        assert!(err.contains("line 2"), "{err}");
        assert!(parse_actions("[[-1, 2]]", FRONT).is_err());
        assert!(parse_actions("[[1.5, 2]]", FRONT).is_err());
        assert_eq!(element_lines("[[1,2],\n[3,4],\n\n[5,6]]"), vec![1, 2, 4]);
    }

    const FRONT: &[Approach] = &[Approach::Front];

    #[test]
    fn an_action_names_its_approach_among_the_episodes() {
        let both = [Approach::Front, Approach::Top];
        let ok = parse_actions("[[1, 2, \"top\"], [3, 4, \"front\"], [5, 6]]", &both).unwrap();
        assert_eq!(
            ok,
            vec![
                Action::at(1, 2 * 64 + 1),
                Action::at(0, 4 * 64 + 3),
                Action::at(0, 6 * 64 + 5)
            ]
        );
        let err = format!(
            "{:#}",
            parse_actions("[[1, 2, \"top\"]]", FRONT).unwrap_err()
        );
        assert!(
            err.contains("not among") && err.contains("--approaches"),
            "{err}"
        );
        let err = format!(
            "{:#}",
            parse_actions("[[1, 2, \"side\"]]", &both).unwrap_err()
        );
        assert!(err.contains("unknown approach \"side\""), "{err}");
        let err = format!("{:#}", parse_actions("[[1, 2, 1]]", &both).unwrap_err());
        assert!(err.contains("must be a name"), "{err}");
    }
}
