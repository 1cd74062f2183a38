//! Behaviour of the learner crate on small networks (the paper-sized one only where its
//! parameter count is needed).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::Tensor;
use unload_actors::policy::ActorPolicy;
use unload_learner::Learner;
use unload_networks::losses::{ClippedDoubleQ, Loss};
use unload_networks::{
    Architecture, EncodedWeights, LearnerConfig, NetworkConfig, PolicyWeights, Precision,
    checkpoint_exists, load_policy_weights, read_meta,
};
use unload_types::transition::{MASK_WORDS, NUM_ACTIONS, OBS_BYTES, OBS_CHANNELS};
use unload_types::{Batch, Transition, WorkspaceMask};

/// The quick preset's learner on width / 16, batch 4, fp32 (`networks/tests/small_learner.toml`).
fn small_config() -> LearnerConfig {
    let config: LearnerConfig =
        toml::from_str(include_str!("../../networks/tests/small_learner.toml")).unwrap();
    config.validate().unwrap();
    config
}

/// Pixels in the left quarter of the image (columns 0..16) are in the workspace.
fn left_quarter_mask() -> WorkspaceMask {
    let bits: Vec<bool> = (0..NUM_ACTIONS).map(|i| i % 64 < 16).collect();
    WorkspaceMask::from_bools(&bits)
}

fn random_images(rng: &mut ChaCha8Rng, n: usize) -> Vec<u8> {
    (0..n * OBS_BYTES).map(|_| rng.random()).collect()
}

fn batch(n: usize, seed: u64) -> Batch {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mask = left_quarter_mask();
    Batch {
        obs: random_images(&mut rng, n),
        next_obs: random_images(&mut rng, n),
        next_mask: (0..n).flat_map(|_| mask.0).collect(),
        actions: (0..n)
            .map(|_| rng.random_range(0..NUM_ACTIONS as u16))
            .collect(),
        rewards: (0..n).map(|i| (i % 2) as f32 * 2.0).collect(),
        discounts: (0..n).map(|i| if i == 0 { 0.0 } else { 1.0 }).collect(),
        weights: vec![1.0; n],
        // Sample keys and other replay bookkeeping: unused by the learner.
        ..Default::default()
    }
}

fn values(t: &Tensor) -> Vec<f32> {
    let t = t.detach().contiguous().to_kind(tch::Kind::Float);
    let mut out = vec![0f32; t.numel()];
    let n = out.len();
    t.copy_data(&mut out, n);
    out
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir =
        std::env::temp_dir().join(format!("unload-learner-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn network_maps_images_to_k_q_maps() {
    let config = small_config();
    let learner = Learner::new(config).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let maps = learner.online_q(&random_images(&mut rng, 3), 3).unwrap();
    assert_eq!(maps.len(), 2);
    for map in &maps {
        assert_eq!(map.size(), vec![3, 4096]);
    }
    assert_ne!(
        values(&maps[0]),
        values(&maps[1]),
        "decoders must have their own weights"
    );
}

#[test]
fn parameter_count_matches_the_architecture() {
    // Closed form, widths divided by d: conv(i, o, k) = i*o*k*k + o;
    // ConvBlock(i -> f, f, f) = conv(i,f,1) + conv(f,f,3) + conv(f,f,1) + conv(i,f,1);
    // Identity(f) = conv(f,f,1) + conv(f,f,3) + conv(f,f,1). Each decoder ends as
    // ravens' ResNet43_8s: ConvBlock(64 -> 16, 16, 1) then Identity(1 -> 16, 16, 1).
    let closed_form = |d: usize| {
        let w = |c: usize| (c / d).max(1);
        let conv = |i: usize, o: usize, k: usize| i * o * k * k + o;
        let block = |i, f| conv(i, f, 1) + conv(f, f, 3) + conv(f, f, 1) + conv(i, f, 1);
        let identity = |f| conv(f, f, 1) + conv(f, f, 3) + conv(f, f, 1);
        let encoder = conv(3, w(64), 3)
            + block(w(64), w(64))
            + identity(w(64))
            + block(w(64), w(128))
            + identity(w(128))
            + block(w(128), w(256))
            + identity(w(256))
            + block(w(256), w(512))
            + identity(w(512));
        let (c16, c64) = (w(16), w(64));
        let last_conv = conv(c64, c16, 1) + conv(c16, c16, 3) + conv(c16, 1, 1) + conv(c64, 1, 1);
        let last_identity = conv(1, c16, 1) + conv(c16, c16, 3) + conv(c16, 1, 1);
        let decoder = block(w(512), w(256))
            + identity(w(256))
            + block(w(256), w(128))
            + identity(w(128))
            + block(w(128), w(64))
            + identity(w(64))
            + last_conv
            + last_identity;
        encoder + 2 * decoder
    };
    let count = |width_divisor| {
        Architecture::new(NetworkConfig {
            critics: 2,
            width_divisor,
            q_maps: 1,
            height_input: false,
        })
        .param_count()
    };
    for d in [1, 2, 4, 8, 16] {
        assert_eq!(count(d), closed_form(d), "width divisor {d}");
    }
    // The paper network (K = 2, full width) and the quick preset's width (/ 4).
    assert_eq!(count(1), 11_990_822);
    assert_eq!(count(4), 752_270);

    let config = small_config();
    let learner = Learner::new(config.clone()).unwrap();
    let actual: usize = learner.online_params().iter().map(|t| t.numel()).sum();
    assert_eq!(actual, Architecture::new(config.network).param_count());
}

#[test]
fn one_update_lowers_the_loss_on_its_batch() {
    let mut config = small_config();
    config.learning_rate = 1e-3;
    let mut learner = Learner::new(config).unwrap();
    let b = batch(4, 2);
    let before = learner.loss(&b).unwrap();
    let stats = learner.update(&b).unwrap();
    let after = learner.loss(&b).unwrap();
    assert!(
        (stats.loss - before).abs() < 1e-5 * before.max(1.0),
        "{} vs {before}",
        stats.loss
    );
    assert!(after < before, "loss {before} -> {after}");
    assert_eq!(stats.updates, 1);
    assert_eq!(stats.priorities.len(), 4);
    assert!(stats.priorities.iter().all(|p| p.is_finite() && *p >= 0.0));
}

#[test]
fn bf16_update_lowers_the_loss_and_keeps_fp32_masters() {
    let mut config = small_config();
    config.learning_rate = 1e-3;
    config.precision = Precision::Bf16;
    let mut learner = Learner::new(config).unwrap();
    assert_eq!(learner.runtime().compute, tch::Kind::BFloat16);
    let b = batch(4, 3);
    let before = learner.loss(&b).unwrap();
    learner.update(&b).unwrap();
    assert!(learner.loss(&b).unwrap() < before);
    assert!(
        learner
            .online_params()
            .iter()
            .all(|p| p.kind() == tch::Kind::Float)
    );
}

#[test]
fn target_moves_by_exactly_tau_toward_online() {
    let config = small_config();
    let tau = config.tau;
    let mut learner = Learner::new(config).unwrap();
    learner.update(&batch(4, 4)).unwrap(); // target and online now differ
    let old_target: Vec<Vec<f32>> = learner.target_params().iter().map(values).collect();
    learner.update(&batch(4, 5)).unwrap();
    let mut checked = 0;
    for ((old, new), online) in old_target
        .iter()
        .zip(learner.target_params())
        .zip(learner.online_params())
    {
        let (new, online) = (values(new), values(online));
        for ((o, n), w) in old.iter().zip(&new).zip(&online) {
            let expected = o + tau as f32 * (w - o);
            assert!(
                (n - expected).abs() <= 1e-6 * (1.0 + expected.abs()),
                "{n} vs {expected}"
            );
            checked += 1;
        }
    }
    assert!(checked > 1000);
}

#[test]
fn masked_exploration_stays_in_the_workspace_at_the_implied_rate() {
    let mut config = small_config();
    let learner = Learner::new(config.clone()).unwrap();
    let mut policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
    let mask = left_quarter_mask();
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let image = random_images(&mut rng, 1);
    let q = policy.q_values(&image).unwrap();
    let samples = 4000;
    let inside = (0..samples)
        .filter(|_| mask.contains(policy.explore_from(&q, &mask, &mut rng) as usize))
        .count();
    // epsilon branch: always inside; softmax branch: outside mass ~ e^-100.
    assert!(
        inside as f64 / samples as f64 >= 0.999,
        "{inside}/{samples}"
    );
    assert!(mask.contains(policy.explore(&image, &mask, &mut rng) as usize));

    // Mask off: the workspace has no pull; about a quarter of the samples fall in it.
    config.mask = false;
    let unmasked = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
    let inside = (0..samples)
        .filter(|_| mask.contains(unmasked.explore_from(&q, &mask, &mut rng) as usize))
        .count();
    let rate = inside as f64 / samples as f64;
    assert!((0.15..0.40).contains(&rate), "mask off: {rate}");
}

#[test]
fn a_lower_softmax_temperature_plays_the_best_pick_more_often() {
    let mask = left_quarter_mask();
    let mut q = vec![0.0f32; NUM_ACTIONS];
    let best = 64 * 5 + 7; // inside W_I, 0.5 above the other 1,023 pixels there
    q[best] = 0.5;
    let share = |temperature: f64| {
        let mut config = small_config();
        config.epsilon = 0.0;
        config.softmax_temperature = temperature;
        let learner = Learner::new(config.clone()).unwrap();
        let policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let samples = 2000;
        let hits = (0..samples)
            .filter(|_| policy.explore_from(&q, &mask, &mut rng) as usize == best)
            .count();
        hits as f64 / samples as f64
    };
    // e^0.5 / (e^0.5 + 1023) at T = 1; e^5 / (e^5 + 1023) = 0.127 at T = 0.1.
    let (paper, cold) = (share(1.0), share(0.1));
    assert!(paper < 0.01, "T = 1: {paper}");
    assert!((0.09..0.17).contains(&cold), "T = 0.1: {cold}");
}

#[test]
fn with_the_reach_check_greedy_and_exploring_pass_over_picks_the_arm_cannot_reach() {
    use unload_sim::{Approach, EnvConfig, SceneFamily, UnloadEnv, seeds::held_out};
    let config = small_config();
    let learner = Learner::new(config.clone()).unwrap();
    let policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
    let env_config = EnvConfig::default()
        .with_scene(SceneFamily::MESSY)
        .with_approaches(vec![Approach::Front])
        .with_reach_check(true);
    let mut env = UnloadEnv::new(env_config).unwrap();
    let observation = env.reset(held_out(SceneFamily::MESSY, 0));
    let mask = WorkspaceMask::from_bools(&observation.workspace_mask);
    let mut check = env.reach_check();
    let verdict = |check: &mut unload_sim::env::ReachCheck, i: usize| {
        check.reachable(&observation, unload_sim::Action::from_flat(i))
    };
    let inside: Vec<usize> = (0..NUM_ACTIONS).filter(|&i| mask.contains(i)).collect();
    let refused = *inside.iter().find(|&&i| !verdict(&mut check, i)).unwrap();
    let passed = *inside.iter().find(|&&i| verdict(&mut check, i)).unwrap();
    // The refused pick is the argmax, the passed one second.
    let mut q = vec![0.0f32; NUM_ACTIONS];
    q[refused] = 10.0;
    q[passed] = 5.0;
    assert_eq!(usize::from(policy.greedy_from(&q, &mask)), refused);
    let taken = policy.greedy_reachable_from(&q, &mask, &observation, &mut check);
    assert_eq!(usize::from(taken), passed);
    // Exploring: the softmax's mass lies on the refused pick; the check passes over it
    // (the epsilon share is uniform in W_I, unchecked, and rarely lands on it).
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let samples = 200;
    let count = |taken: Vec<u16>, i: usize| taken.iter().filter(|&&a| usize::from(a) == i).count();
    let plain: Vec<u16> = (0..samples)
        .map(|_| policy.explore_from(&q, &mask, &mut rng))
        .collect();
    assert!(count(plain, refused) > samples * 3 / 4);
    let checked: Vec<u16> = (0..samples)
        .map(|_| {
            let reached =
                policy.explore_reachable_from(&q, &mask, &observation, &mut rng, &mut check);
            assert_eq!(
                reached.chosen, reached.taken,
                "no aim: the choice is taken as it is"
            );
            reached.taken.flat() as u16
        })
        .collect();
    assert!(
        count(checked.clone(), refused) <= 2,
        "took the refused pick"
    );
    assert!(count(checked, passed) > samples * 3 / 4);
    // A reachable argmax is kept.
    q[passed] = 20.0;
    let taken = policy.greedy_reachable_from(&q, &mask, &observation, &mut check);
    assert_eq!(usize::from(taken), passed);
}

#[test]
fn the_heuristic_prior_adds_its_ranking_to_q_and_greedy_follows_it_by_a_margin() {
    use unload_sim::policy::HeuristicPolicy;
    use unload_sim::{Approach, EnvConfig, SceneFamily, UnloadEnv, seeds::held_out};
    let approaches = vec![Approach::Front, Approach::Top];
    let mut config = small_config();
    config.network.q_maps = approaches.len();
    let learner = Learner::new(config.clone()).unwrap();
    let weights = learner.policy_weights().unwrap();
    let env_config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_approaches(approaches.clone())
        .with_reach_check(true);
    let mut env = UnloadEnv::new(env_config).unwrap();
    let observation = env.reset(held_out(SceneFamily::MIXED, 0));
    let heuristic = HeuristicPolicy::new(&approaches);
    let ranked = heuristic.ranked(&observation);
    assert!(ranked.len() > 3, "{ranked:?}");
    let q = vec![0.25f32; 2 * NUM_ACTIONS];
    let off = ActorPolicy::new(&config, &weights).unwrap();
    assert_eq!(off.with_prior(q.clone(), &observation, &heuristic), q);
    config.heuristic_prior = 1.0;
    let on = ActorPolicy::new(&config, &weights).unwrap();
    let prior = on.with_prior(q.clone(), &observation, &heuristic);
    for (k, action) in ranked.iter().take(4).enumerate() {
        let expected = 0.25 + 0.5f32.powi(k as i32);
        assert!(
            (prior[action.flat()] - expected).abs() < 1e-6,
            "rank {k}: {} instead of {expected}",
            prior[action.flat()]
        );
    }
    // Nothing else is raised (ranks past about 24 add less than f32 resolves at 0.25).
    let flats: Vec<usize> = ranked.iter().map(|a| a.flat()).collect();
    let raised: Vec<usize> = (0..prior.len()).filter(|&i| prior[i] > 0.25).collect();
    assert!(raised.iter().all(|i| flats.contains(i)), "{raised:?}");
    assert!(
        raised.len() >= ranked.len().min(20),
        "{} raised",
        raised.len()
    );
    // Greedy: the heuristic's first where Q is flat; another action where its Q leads by
    // more than the prior's margin, not where it leads by less.
    let mask = WorkspaceMask::from_bools(&observation.workspace_mask);
    let mut check = env.reach_check();
    let first = unload_sim::Action::from_flat(usize::from(on.greedy_from(&prior, &mask)));
    assert_eq!(first, ranked[0]);
    let other = ranked[3].flat();
    let mut q = q;
    q[other] = 0.25 + 0.6;
    let prior = on.with_prior(q.clone(), &observation, &heuristic);
    assert_eq!(usize::from(on.greedy_from(&prior, &mask)), ranked[0].flat());
    q[other] = 0.25 + 1.2;
    let prior = on.with_prior(q.clone(), &observation, &heuristic);
    assert_eq!(usize::from(on.greedy_from(&prior, &mask)), other);
    // The frame path adds it too: greedy_reachable on the network's own Q.
    config.heuristic_prior = 1000.0;
    let mut on = ActorPolicy::new(&config, &weights).unwrap();
    let taken = on.greedy_reachable(&observation, &mask, &mut check, &heuristic);
    let reachable = ranked
        .iter()
        .find(|&&a| check.reachable(&observation, a))
        .unwrap();
    assert_eq!(
        unload_sim::Action::from_flat(usize::from(taken)),
        *reachable
    );
    // And exploring (the epsilon share, a tenth, stays uniform).
    let frame = observation.frame().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let followed = (0..40)
        .filter(|_| {
            let reached = on.explore_reachable(
                &observation,
                &frame,
                &mask,
                &mut rng,
                &mut check,
                &heuristic,
            );
            reached.taken == *reachable
        })
        .count();
    assert!(followed >= 30, "{followed} of 40");
}

#[test]
fn with_an_aim_exploring_stores_the_choice_and_takes_its_aim() {
    use unload_sim::env::face_centre;
    use unload_sim::{
        Action, Approach, EnvConfig, PickAim, SceneFamily, UnloadEnv, seeds::held_out,
    };
    let config = small_config();
    let learner = Learner::new(config.clone()).unwrap();
    let policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
    let env_config = EnvConfig::default()
        .with_scene(SceneFamily::MIXED)
        .with_approaches(vec![Approach::Front])
        .with_reach_check(true)
        .with_aim(PickAim::FaceCentre);
    let mut env = UnloadEnv::new(env_config).unwrap();
    let observation = env.reset(held_out(SceneFamily::MIXED, 0));
    let mask = WorkspaceMask::from_bools(&observation.workspace_mask);
    let mut check = env.reach_check();
    let moved = (0..NUM_ACTIONS)
        .filter(|&i| mask.contains(i))
        .map(Action::from_flat)
        .find(|&a| {
            let aim = face_centre(&observation, a);
            aim != a && check.reachable(&observation, aim)
        })
        .expect("a pixel off its face's centre, whose centre the arm reaches");
    let mut q = vec![0.0f32; NUM_ACTIONS];
    q[moved.flat()] = 10.0;
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let choices: Vec<_> = (0..100)
        .map(|_| policy.explore_reachable_from(&q, &mask, &observation, &mut rng, &mut check))
        .filter(|reached| reached.chosen == moved)
        .collect();
    assert!(
        choices.len() > 75,
        "{} of 100 chose the peak",
        choices.len()
    );
    let aim = face_centre(&observation, moved);
    assert!(choices.iter().all(|reached| reached.taken == aim));
}

#[test]
fn greedy_picks_the_masked_argmax() {
    let config = small_config();
    let learner = Learner::new(config.clone()).unwrap();
    let mut policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
    let mask = left_quarter_mask();
    let mut q = vec![0.0f32; NUM_ACTIONS];
    q[40] = 50.0; // best overall, outside the workspace (column 40)
    q[64 * 3 + 5] = 1.0; // best inside
    assert_eq!(policy.greedy_from(&q, &mask), 64 * 3 + 5);
    let image = random_images(&mut ChaCha8Rng::seed_from_u64(7), 1);
    let q = policy.q_values(&image).unwrap();
    let expected = (0..NUM_ACTIONS)
        .filter(|&i| mask.contains(i))
        .max_by(|&a, &b| q[a].total_cmp(&q[b]))
        .unwrap();
    assert_eq!(policy.greedy(&image, &mask) as usize, expected);

    // Huge, infinite or NaN Q-values (a learner's bad weights) do not pull the choice
    // out of W_I, greedy or exploring.
    let mut wild = vec![f32::NAN; NUM_ACTIONS];
    wild[40] = f32::INFINITY;
    wild[41] = 1e38;
    wild[64 * 3 + 6] = f32::INFINITY;
    assert_eq!(policy.greedy_from(&wild, &mask), 64 * 3 + 6);
    let huge: Vec<f32> = (0..NUM_ACTIONS)
        .map(|i| if mask.contains(i) { -1e38 } else { 1e38 })
        .collect();
    assert!(mask.contains(policy.greedy_from(&huge, &mask) as usize));
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        assert!(mask.contains(policy.explore_from(&huge, &mask, &mut rng) as usize));
    }
}

#[test]
fn policy_q_values_equal_the_target_network_and_priority_is_the_td_error() {
    let config = small_config();
    let mut learner = Learner::new(config.clone()).unwrap();
    learner.update(&batch(4, 8)).unwrap();
    let weights = learner.policy_weights().unwrap();
    assert_eq!(weights.version, 1);
    let blob = PolicyWeights::from_bytes(&weights.to_bytes()).unwrap();
    assert_eq!(blob, weights);
    let mut policy = ActorPolicy::new(&config, &blob).unwrap();
    assert_eq!(policy.version(), 1);

    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let (s, s2) = (random_images(&mut rng, 1), random_images(&mut rng, 1));
    let (q, q2) = (policy.q_values(&s).unwrap(), policy.q_values(&s2).unwrap());
    let mask = left_quarter_mask();
    let action = 70u16;
    let transition = Transition {
        obs: s.clone().try_into().unwrap(),
        next_obs: s2.clone().try_into().unwrap(),
        next_mask: mask,
        reward: 1.0,
        discount: 1.0,
        priority: f32::NAN,
        action,
        step: 0,
        actor_id: 0,
        episode_id: 0,
        weight_version: 1,
    };
    let best = policy.greedy_from(&q2, &mask) as usize;
    let expected = (1.0 + config.gamma * q2[best] - q[action as usize]).abs();
    assert!((policy.initial_priority(&transition) - expected).abs() < 1e-5);
    let terminal = Transition {
        discount: 0.0,
        ..transition
    };
    assert!((policy.initial_priority(&terminal) - (1.0 - q[action as usize]).abs()).abs() < 1e-5);
    assert!(policy.take_error().is_none());

    // The policy's Q-values are the min over the target critics.
    // (a fresh learner's target equals its online network)
    let fresh = Learner::new(config.clone()).unwrap();
    let mut fresh_policy = ActorPolicy::new(&config, &fresh.policy_weights().unwrap()).unwrap();
    let maps = fresh.online_q(&s, 1).unwrap();
    let min = values(&maps[0].minimum(&maps[1]));
    let from_policy = fresh_policy.q_values(&s).unwrap();
    for (a, b) in min.iter().zip(&from_policy) {
        assert!((a - b).abs() < 1e-5);
    }

    // Wrong network shape is refused.
    let mut other = config.clone();
    other.network.width_divisor = 8;
    let wrong = Learner::new(other).unwrap().policy_weights().unwrap();
    assert!(fresh_policy.set_weights(&wrong).is_err());

    // Encoded weights are written into the policy's own layout; a payload with a NaN is
    // refused and the policy acts on with what it had.
    let mut reseeded = config.clone();
    reseeded.seed += 1;
    let mut newer = Learner::new(reseeded).unwrap().policy_weights().unwrap();
    newer.version = 5;
    // s2: a state no policy has cached.
    let s2: Vec<u8> = s.iter().map(|b| b.wrapping_add(1)).collect();
    let mut reference = ActorPolicy::new(&config, &newer).unwrap();
    let (expected, expected2) = (
        reference.q_values(&s).unwrap(),
        reference.q_values(&s2).unwrap(),
    );
    assert_ne!(expected, from_policy, "another seed, other Q-values");
    let bytes = newer.to_bytes();
    fresh_policy
        .set_weights_encoded(&EncodedWeights::parse(&bytes).unwrap(), None)
        .unwrap();
    assert_eq!(fresh_policy.version(), 5);
    assert_eq!(fresh_policy.q_values(&s).unwrap(), expected);
    let mut poisoned = newer.clone();
    poisoned.version = 6;
    let last = poisoned.tensors.len() - 1;
    poisoned.tensors[last].data[0] = f32::NAN;
    let bytes = poisoned.to_bytes();
    let error = fresh_policy
        .set_weights_encoded(&EncodedWeights::parse(&bytes).unwrap(), None)
        .unwrap_err();
    assert!(format!("{error:#}").contains("non-finite"), "{error:#}");
    assert_eq!(fresh_policy.version(), 5);
    assert_eq!(fresh_policy.q_values(&s2).unwrap(), expected2);
    // Loaded twice, the spare set takes its turn: the same values again.
    let bytes = newer.to_bytes();
    fresh_policy
        .set_weights_encoded(&EncodedWeights::parse(&bytes).unwrap(), None)
        .unwrap();
    assert_eq!(fresh_policy.q_values(&s).unwrap(), expected);
}

/// Transition `i` of `batch`, as an actor would have recorded it.
fn transition_of(batch: &Batch, i: usize) -> Transition {
    let (o, m) = (OBS_BYTES, Batch::MASK_STRIDE);
    Transition {
        obs: batch.obs[i * o..(i + 1) * o].try_into().unwrap(),
        next_obs: batch.next_obs[i * o..(i + 1) * o].try_into().unwrap(),
        next_mask: WorkspaceMask(batch.next_mask[i * m..(i + 1) * m].try_into().unwrap()),
        reward: batch.rewards[i],
        discount: batch.discounts[i],
        priority: f32::NAN,
        action: batch.actions[i],
        step: 0,
        actor_id: 0,
        episode_id: 0,
        weight_version: 0,
    }
}

#[test]
fn actor_initial_priority_equals_the_learner_priority() {
    // On a fresh learner the online and target critics are equal, so the actors'
    // |r + gamma d V(s') - min_k Qbar_k(s, a)| and the learner's |y - min_k Q_k(s, a)|
    // are the same number: the two TD-target definitions must not drift apart.
    let b = batch(6, 40);
    let mut by_setting = Vec::new();
    for masked_target in [true, false] {
        let mut config = small_config();
        config.masked_target = masked_target;
        let mut learner = Learner::new(config.clone()).unwrap();
        let mut policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap()).unwrap();
        let actor: Vec<f32> = (0..b.len())
            .map(|i| policy.initial_priority(&transition_of(&b, i)))
            .collect();
        assert!(policy.take_error().is_none());
        let learned = learner.update(&b).unwrap().priorities;
        for (i, (a, l)) in actor.iter().zip(&learned).enumerate() {
            assert!(
                (a - l).abs() <= 1e-4 * (1.0 + l.abs()),
                "masked_target = {masked_target}, transition {i}: actor {a}, learner {l}"
            );
        }
        by_setting.push(learned);
    }
    // The data must tell the two targets apart, or the check above proves nothing.
    let gap = by_setting[0]
        .iter()
        .zip(&by_setting[1])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(
        gap > 1e-3,
        "masked and raw targets agree on this batch ({gap})"
    );
}

#[test]
fn checkpoint_round_trip_and_resume() {
    let config = small_config();
    let mut learner = Learner::new(config.clone()).unwrap();
    for seed in 0..2 {
        learner.update(&batch(4, 10 + seed)).unwrap();
    }
    let root = temp_dir("roundtrip");
    let dir = root.join("ckpt");
    learner
        .save_checkpoint(&dir, serde_json::json!({"env_steps": 123}))
        .unwrap();
    learner
        .save_checkpoint(&dir, serde_json::json!({"env_steps": 124}))
        .unwrap(); // replaces
    let (mut resumed, meta) = Learner::resume(&dir, config.clone()).unwrap();
    assert_eq!(meta.extra["env_steps"], 124);
    assert_eq!(resumed.updates(), 2);
    let image = random_images(&mut ChaCha8Rng::seed_from_u64(11), 2);
    let (a, b) = (
        learner.online_q(&image, 2).unwrap(),
        resumed.online_q(&image, 2).unwrap(),
    );
    assert_eq!(values(&a[0]), values(&b[0]));
    assert_eq!(values(&a[1]), values(&b[1]));
    // Same next update: weights, target and Adam state were restored exactly.
    let next = batch(4, 20);
    let (s1, s2) = (
        learner.update(&next).unwrap(),
        resumed.update(&next).unwrap(),
    );
    assert_eq!(s1, s2);
    assert_eq!(resumed.updates(), 3);
    let (weights, saved_config) = load_policy_weights(&dir).unwrap();
    assert_eq!((weights.version, saved_config), (2, config));
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn missing_partial_and_mismatched_checkpoints_are_clear_errors() {
    let config = small_config();
    let learner = Learner::new(config.clone()).unwrap();
    let root = temp_dir("corrupt");
    let missing = format!("{:#}", read_meta(&root.join("nothing")).unwrap_err());
    assert!(missing.contains("no checkpoint"), "{missing}");

    let dir = root.join("ckpt");
    learner
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    let mut other = config.clone();
    other.network.critics = 3;
    let mismatch = format!("{:#}", Learner::resume(&dir, other).err().unwrap());
    assert!(
        mismatch.contains("K = 2") && mismatch.contains("K = 3"),
        "{mismatch}"
    );

    let file = dir.join("adam_v.safetensors");
    let len = std::fs::metadata(&file).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&file)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    let partial = format!("{:#}", Learner::resume(&dir, config.clone()).err().unwrap());
    assert!(partial.contains("partial"), "{partial}");

    std::fs::remove_file(dir.join("checkpoint.json")).unwrap();
    let incomplete = format!("{:#}", Learner::resume(&dir, config).err().unwrap());
    assert!(
        incomplete.contains("not a complete checkpoint"),
        "{incomplete}"
    );
    std::fs::remove_dir_all(root).unwrap();
}

/// Two updates on the small network, so that weights, target and Adam state are set.
fn trained_learner() -> Learner {
    let mut learner = Learner::new(small_config()).unwrap();
    for seed in 0..2 {
        learner.update(&batch(4, 50 + seed)).unwrap();
    }
    learner
}

#[test]
fn a_crash_between_the_renames_resumes_from_the_previous_checkpoint() {
    let learner = trained_learner();
    let root = temp_dir("interrupted");
    let (dir, old) = (root.join("ckpt"), root.join(".ckpt.old"));
    assert!(!checkpoint_exists(&dir));
    learner
        .save_checkpoint(&dir, serde_json::json!({"env_steps": 7}))
        .unwrap();
    assert!(checkpoint_exists(&dir));
    // The state a save leaves when it dies after moving the checkpoint aside.
    std::fs::rename(&dir, &old).unwrap();
    assert!(checkpoint_exists(&dir));
    assert_eq!(read_meta(&dir).unwrap().updates, 2);
    let (resumed, meta) = Learner::resume(&dir, small_config()).unwrap();
    assert_eq!(
        (resumed.updates(), &meta.extra["env_steps"]),
        (2, &7.into())
    );
    let image = random_images(&mut ChaCha8Rng::seed_from_u64(12), 1);
    assert_eq!(
        values(&learner.online_q(&image, 1).unwrap()[0]),
        values(&resumed.online_q(&image, 1).unwrap()[0])
    );
    assert_eq!(load_policy_weights(&dir).unwrap().0.version, 2);
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn saving_after_an_interrupted_save_keeps_a_good_checkpoint() {
    let mut learner = trained_learner();
    let root = temp_dir("resave");
    let (dir, old, tmp) = (
        root.join("ckpt"),
        root.join(".ckpt.old"),
        root.join(".ckpt.tmp"),
    );
    learner
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    // After the first rename, with the next save's directory half written.
    std::fs::rename(&dir, &old).unwrap();
    std::fs::create_dir(&tmp).unwrap();
    std::fs::write(tmp.join("online.safetensors"), b"partial").unwrap();
    learner.update(&batch(4, 60)).unwrap();
    learner
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    assert_eq!(
        Learner::resume(&dir, small_config()).unwrap().0.updates(),
        3
    );
    assert!(!old.exists() && !tmp.exists());

    // Both present (a save died before removing the fallback), the checkpoint
    // truncated: the save replaces both.
    std::fs::create_dir(&old).unwrap();
    for entry in std::fs::read_dir(&dir).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), old.join(entry.file_name())).unwrap();
    }
    let file = dir.join("target.safetensors");
    let len = std::fs::metadata(&file).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&file)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    learner.update(&batch(4, 61)).unwrap();
    learner
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    assert_eq!(
        Learner::resume(&dir, small_config()).unwrap().0.updates(),
        4
    );
    assert!(!old.exists());
    std::fs::remove_dir_all(root).unwrap();
}

/// Flips one byte in the middle of `file`, keeping its size.
fn flip_byte(file: &std::path::Path) {
    let mut bytes = std::fs::read(file).unwrap();
    let at = bytes.len() / 2;
    bytes[at] ^= 0x01;
    std::fs::write(file, bytes).unwrap();
}

#[test]
fn a_tensor_file_corrupted_in_place_is_refused() {
    let learner = trained_learner();
    let root = temp_dir("bitflip");
    let dir = root.join("ckpt");
    for part in ["online", "target", "adam_m", "adam_v"] {
        learner
            .save_checkpoint(&dir, serde_json::Value::Null)
            .unwrap();
        let file = format!("{part}.safetensors");
        flip_byte(&dir.join(&file));
        let error = format!("{:#}", Learner::resume(&dir, small_config()).err().unwrap());
        assert!(
            error.contains(&file)
                && error.contains("corrupt")
                && error.contains("older checkpoint or start fresh"),
            "{error}"
        );
    }
    // Evaluation reads only the target critics, and checks them too.
    learner
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    flip_byte(&dir.join("target.safetensors"));
    let error = format!("{:#}", load_policy_weights(&dir).unwrap_err());
    assert!(
        error.contains("target.safetensors") && error.contains("corrupt"),
        "{error}"
    );
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn format_1_checkpoints_load_without_checksums() {
    let learner = trained_learner();
    let root = temp_dir("format1");
    let dir = root.join("ckpt");
    learner
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    let manifest = dir.join("checkpoint.json");
    let mut meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&manifest).unwrap()).unwrap();
    assert_eq!(meta["format"], 2);
    meta.as_object_mut().unwrap().remove("checksums");
    std::fs::write(&manifest, serde_json::to_vec(&meta).unwrap()).unwrap();
    // Format 2 without checksums is a damaged manifest.
    let error = format!("{:#}", read_meta(&dir).unwrap_err());
    assert!(error.contains("no checksum"), "{error}");
    // Format 1 (written before checksums) loads, with a warning on stderr.
    meta["format"] = 1.into();
    std::fs::write(&manifest, serde_json::to_vec(&meta).unwrap()).unwrap();
    assert_eq!(
        Learner::resume(&dir, small_config()).unwrap().0.updates(),
        2
    );
    std::fs::remove_dir_all(root).unwrap();
}

#[test]
fn nan_loss_is_an_error_and_leaves_the_state() {
    let config = small_config();
    let mut learner = Learner::new(config).unwrap();
    learner.update(&batch(4, 30)).unwrap();
    let before: Vec<Vec<f32>> = learner.online_params().iter().map(values).collect();
    let mut poisoned = batch(4, 31);
    poisoned.rewards[2] = f32::NAN;
    let error = format!("{:#}", learner.update(&poisoned).unwrap_err());
    assert!(error.contains("NaN"), "{error}");
    assert_eq!(learner.updates(), 1);
    let after: Vec<Vec<f32>> = learner.online_params().iter().map(values).collect();
    assert_eq!(before, after);
    // Training goes on from the last good state.
    learner.update(&batch(4, 32)).unwrap();
    assert_eq!(learner.updates(), 2);

    let mut weights = learner.policy_weights().unwrap();
    weights.tensors[0].data[0] = f32::INFINITY;
    assert!(weights.validate().is_err());
    let bad_batch = Batch {
        next_mask: vec![0; MASK_WORDS],
        ..batch(4, 33)
    };
    assert!(learner.update(&bad_batch).is_err());
}

#[test]
fn cuda_runs_where_libtorch_sees_a_gpu_and_is_a_clear_error_elsewhere() {
    let mut config = small_config();
    config.device = unload_networks::DeviceChoice::Cuda;
    let result = Learner::new(config);
    if tch::Cuda::is_available() {
        result.expect("libtorch sees a GPU: the learner must start on it");
        return;
    }
    let error = format!("{:#}", result.err().unwrap());
    assert!(error.contains("cuda") && error.contains("cpu"), "{error}");
}

/// A test-only loss: the paper's, with every priority 7.
#[derive(Debug)]
struct PrioritySeven(ClippedDoubleQ);

impl Loss for PrioritySeven {
    fn targets(
        &self,
        next_maps: &[Tensor],
        rewards: &Tensor,
        discounts: &Tensor,
        next_bias: Option<&Tensor>,
    ) -> anyhow::Result<Tensor> {
        self.0.targets(next_maps, rewards, discounts, next_bias)
    }

    fn loss(&self, q_taken: &[Tensor], y: &Tensor, weights: &Tensor) -> anyhow::Result<Tensor> {
        self.0.loss(q_taken, y, weights)
    }

    fn priorities(&self, _q_taken: &[Tensor], y: &Tensor) -> anyhow::Result<Tensor> {
        Ok(y.ones_like() * 7.0)
    }
}

#[test]
fn a_loss_given_to_the_learner_and_the_policy_sets_both_their_priorities() {
    let config = small_config();
    let seven = || Box::new(PrioritySeven(ClippedDoubleQ { gamma: 0.5 }));
    let mut learner = Learner::new(config.clone()).unwrap().with_loss(seven());
    let mut policy = ActorPolicy::new(&config, &learner.policy_weights().unwrap())
        .unwrap()
        .with_loss(seven());
    let b = batch(6, 40);
    for i in 0..b.len() {
        assert_eq!(policy.initial_priority(&transition_of(&b, i)), 7.0);
    }
    assert!(policy.take_error().is_none());
    assert_eq!(learner.update(&b).unwrap().priorities, [7.0; 6]);
}

#[test]
fn one_q_map_per_approach_trains_acts_and_travels_as_weights() {
    let mut config = small_config();
    config.network.q_maps = 2;
    config.validate().unwrap();
    let mut learner = Learner::new(config.clone()).unwrap();
    // Actions on the second map (the second approach) train.
    let mut on_both = batch(8, 11);
    on_both.actions[1] += NUM_ACTIONS as u16;
    learner.update(&on_both).unwrap();
    let mut beyond = batch(8, 12);
    beyond.actions[0] = 2 * NUM_ACTIONS as u16;
    let error = learner.update(&beyond).unwrap_err().to_string();
    assert!(error.contains("2 Q maps"), "{error}");

    // The weights carry both maps; the actors' policy reads them and acts on either.
    let bytes = learner.policy_weights().unwrap().to_bytes();
    let weights = PolicyWeights::from_bytes(&bytes).unwrap();
    assert_eq!(weights.network.q_maps, 2);
    let mut policy = ActorPolicy::new(&config, &weights).unwrap();
    let image = random_images(&mut ChaCha8Rng::seed_from_u64(5), 1);
    assert_eq!(policy.q_values(&image).unwrap().len(), 2 * NUM_ACTIONS);
    let mask = left_quarter_mask();
    let mut q = vec![0.0f32; 2 * NUM_ACTIONS];
    q[NUM_ACTIONS + 64 * 2 + 3] = 1.0; // best inside W_I, on the second map
    q[NUM_ACTIONS + 40] = 9.0; // outside W_I
    assert_eq!(
        policy.greedy_from(&q, &mask) as usize,
        NUM_ACTIONS + 64 * 2 + 3
    );
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let picks: Vec<usize> = (0..400)
        .map(|_| policy.explore_from(&q, &mask, &mut rng) as usize)
        .collect();
    assert!(
        picks
            .iter()
            .all(|&a| a < 2 * NUM_ACTIONS && mask.contains(a % NUM_ACTIONS))
    );
    // A one-map policy refuses two-map weights.
    assert!(ActorPolicy::new(&small_config(), &weights).is_err());
}

#[test]
fn the_random_shift_changes_what_an_update_sees_and_repeats_with_the_seed() {
    let shifted = || {
        let mut config = small_config();
        config.random_shift = 4;
        Learner::new(config).unwrap()
    };
    let b = batch(4, 5);
    let plain = Learner::new(small_config()).unwrap().update(&b).unwrap();
    let (first, again) = (shifted().update(&b).unwrap(), shifted().update(&b).unwrap());
    assert_eq!(
        first, again,
        "the same seed and update draw the same shifts"
    );
    assert_ne!(
        first.loss, plain.loss,
        "the shift changed nothing the loss sees"
    );
}

#[test]
fn only_a_height_input_network_reads_the_height_channel() {
    let frame = random_images(&mut ChaCha8Rng::seed_from_u64(9), 1);
    let mut taller = frame.clone();
    for pixel in taller.chunks_exact_mut(OBS_CHANNELS) {
        pixel[3] = pixel[3].wrapping_add(50);
    }
    let mut recoloured = frame.clone();
    recoloured[0] = recoloured[0].wrapping_add(128);
    for height_input in [false, true] {
        let mut config = small_config();
        config.network.height_input = height_input;
        let learner = Learner::new(config.clone()).unwrap();
        let weights =
            PolicyWeights::from_bytes(&learner.policy_weights().unwrap().to_bytes()).unwrap();
        assert_eq!(weights.network.height_input, height_input);
        let mut policy = ActorPolicy::new(&config, &weights).unwrap();
        let (q, q_taller) = (
            policy.q_values(&frame).unwrap(),
            policy.q_values(&taller).unwrap(),
        );
        assert_eq!(q != q_taller, height_input, "height_input = {height_input}");
        let online = |f: &[u8]| values(&learner.online_q(f, 1).unwrap()[0]);
        assert_eq!(online(&frame) != online(&taller), height_input);
        // The colour is read either way.
        assert_ne!(policy.q_values(&recoloured).unwrap(), q);
    }
}

#[test]
fn a_reset_shrinks_the_online_critics_on_its_update_and_leaves_the_target() {
    let resetting = |every: u64| {
        let mut config = small_config();
        config.reset_every_updates = every;
        Learner::new(config).unwrap()
    };
    let flat = |ts: &[Tensor]| ts.iter().flat_map(values).collect::<Vec<f32>>();
    let b = batch(4, 5);
    let mut learners = [resetting(0), resetting(2), resetting(2)];
    let [plain, reset, again] = &mut learners;
    for learner in [&mut *plain, &mut *reset, &mut *again] {
        learner.update(&b).unwrap();
    }
    assert_eq!(
        flat(reset.online_params()),
        flat(plain.online_params()),
        "nothing is reset before the second update"
    );
    for learner in [&mut *plain, &mut *reset, &mut *again] {
        learner.update(&b).unwrap();
    }
    assert_ne!(flat(reset.online_params()), flat(plain.online_params()));
    assert_eq!(flat(reset.online_params()), flat(again.online_params()));
    assert_eq!(
        flat(reset.target_params()),
        flat(plain.target_params()),
        "the reset moved the target critics"
    );
    // Fresh biases are zero: a reset keeping half leaves half of each trained bias. The
    // weights moved halfway toward a fresh Xavier draw, not toward the run's first one.
    let initial = reset.architecture().init_params(reset.config().seed);
    let layers = reset.online_params().iter().zip(plain.online_params());
    for ((shrunk, trained), initial) in layers.zip(&initial) {
        let shape = trained.size();
        let (shrunk, trained, initial) = (values(shrunk), values(trained), values(initial));
        if shape.len() == 1 {
            for (s, t) in shrunk.iter().zip(&trained) {
                assert!((s - 0.5 * t).abs() <= 1e-6 * t.abs().max(1.0), "{s} {t}");
            }
            continue;
        }
        let fresh: Vec<f32> = shrunk
            .iter()
            .zip(&trained)
            .map(|(s, t)| 2.0 * s - t)
            .collect();
        let receptive = shape[2] * shape[3];
        let bound = (6.0 / ((shape[0] + shape[1]) * receptive) as f32).sqrt();
        let largest = fresh.iter().fold(0f32, |m, v| m.max(v.abs()));
        assert!(
            largest <= bound + 1e-5,
            "not a Xavier draw: {largest} > {bound}"
        );
        let same = fresh
            .iter()
            .zip(&initial)
            .filter(|(f, i)| (*f - *i).abs() < 1e-4)
            .count();
        assert!(
            same * 10 <= fresh.len(),
            "the reset shrank toward the first draw: {same} of {}",
            fresh.len()
        );
    }
    // Adam starts again: its step count is 0 after the reset.
    let dir = temp_dir("reset-adam");
    reset
        .save_checkpoint(&dir, serde_json::Value::Null)
        .unwrap();
    let meta = unload_networks::checkpoint::read_meta(&dir).unwrap();
    assert_eq!((meta.updates, meta.adam_step), (2, 0));
}
