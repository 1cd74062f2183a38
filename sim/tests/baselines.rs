//! The observation-only heuristic: it reads no ground truth, aims at the highest front
//! face, and clears most of the paper's wall.

use unload_sim::policy::{HeuristicPolicy, Policy};
use unload_sim::rollout::run_episode;
use unload_sim::{EnvConfig, SceneFamily, UnloadEnv};

#[test]
fn the_heuristic_ignores_the_segmentation_and_aims_at_the_top_row() {
    let mut env = UnloadEnv::new(EnvConfig::default()).unwrap();
    let observation = env.reset(0);
    let action = HeuristicPolicy.act(&observation);
    let mut blind = observation.clone();
    blind.segmentation.fill(-2);
    assert_eq!(HeuristicPolicy.act(&blind), action);
    // Ids 36..41 are the top row of the paper's wall.
    let seen = observation.segmentation[action.index()];
    assert!(
        (36..42).contains(&seen),
        "aimed at parcel {seen} ({action:?})"
    );
}

#[test]
fn the_heuristic_clears_most_of_the_paper_wall_and_picks_on_mixed_walls() {
    for (family, least) in [(SceneFamily::Paper, 0.6), (SceneFamily::Mixed, 0.3)] {
        let mut env = UnloadEnv::new(EnvConfig::default().with_scene(family)).unwrap();
        for seed in 0..2 {
            let summary = run_episode(&mut env, &mut HeuristicPolicy, seed, |_, _| Ok(())).unwrap();
            assert!(
                summary.pick_rate >= least,
                "{family:?} seed {seed}: {summary:?}"
            );
        }
    }
}
