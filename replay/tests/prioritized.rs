//! The data structure: sampling frequencies, totals, IS weights, keys, frames.

use unload_replay::{
    OBS_BYTES, PrioritizedReplay, ReplayConfig, ReplayParams, SampleKey, Transition, WorkspaceMask,
};

fn params(capacity: usize, alpha: f64) -> ReplayParams {
    ReplayParams {
        capacity,
        alpha,
        ..ReplayConfig::default().replay
    }
}

/// Transition `step` of an actor's episode; its obs encodes (actor, step) and its
/// next obs equals the following step's obs.
fn transition(actor: u32, step: u16, priority: f32) -> Transition {
    let frame = |s: u16| {
        let mut f = [0u8; OBS_BYTES];
        f[..4].copy_from_slice(&actor.to_le_bytes());
        f[4..6].copy_from_slice(&s.to_le_bytes());
        f[OBS_BYTES - 1] = s as u8;
        f
    };
    Transition {
        obs: frame(step),
        next_obs: frame(step + 1),
        next_mask: WorkspaceMask([u64::from(step); 64]),
        reward: f32::from(step),
        discount: 1.0,
        priority,
        action: step % 4096,
        step,
        actor_id: actor,
        episode_id: 0,
        weight_version: 3,
    }
}

#[test]
fn sampled_frequencies_match_priorities() {
    // Chi-square test of 64 x 1000 draws against P(i) = p_i^a / sum p^a.
    let mut replay = PrioritizedReplay::new(params(16, 0.6));
    let priorities: Vec<f32> = (1..=16).map(|i| i as f32).collect();
    for (i, &p) in priorities.iter().enumerate() {
        replay.insert(&transition(0, i as u16, p));
    }
    let mut counts = [0u64; 16];
    for _ in 0..1000 {
        let batch = replay.sample(64).unwrap();
        for key in &batch.keys {
            counts[key.slot as usize] += 1;
        }
    }
    let total: f64 = priorities.iter().map(|p| f64::from(*p).powf(0.6)).sum();
    let draws = 64_000.0;
    let chi2: f64 = priorities
        .iter()
        .zip(counts)
        .map(|(p, c)| {
            let expected = draws * f64::from(*p).powf(0.6) / total;
            (c as f64 - expected).powi(2) / expected
        })
        .sum();
    // 15 degrees of freedom: P(chi2 > 37.7) = 0.001. Stratified draws only lower it.
    assert!(chi2 < 37.7, "chi2 = {chi2}, counts {counts:?}");
}

#[test]
fn uniform_when_alpha_is_zero() {
    let mut replay = PrioritizedReplay::new(params(8, 0.0));
    for i in 0..8 {
        replay.insert(&transition(0, i, 1.0 + 100.0 * f32::from(i)));
    }
    let mut counts = [0u64; 8];
    for _ in 0..500 {
        let batch = replay.sample(64).unwrap();
        assert!(batch.weights.iter().all(|w| *w == 1.0));
        for key in &batch.keys {
            counts[key.slot as usize] += 1;
        }
    }
    for c in counts {
        assert!((3600..=4400).contains(&c), "{counts:?}");
    }
}

#[test]
fn totals_stay_exact_through_updates_and_evictions() {
    // alpha = 1 with integer priorities: every partial sum is exact in f64.
    let mut replay = PrioritizedReplay::new(params(100, 1.0));
    let mut model = std::collections::HashMap::new();
    let mut keys = Vec::new();
    for i in 0..350u32 {
        let p = (i % 17 + 1) as f32;
        let key = replay.insert(&transition(0, i as u16, p));
        model.insert(key.slot, p as f64);
        keys.push(key);
        if i % 7 == 0 {
            // Update a few live and a few evicted keys.
            let some: Vec<SampleKey> = keys.iter().rev().step_by(13).take(10).copied().collect();
            let new: Vec<f32> = some.iter().map(|k| (k.generation % 5 + 1) as f32).collect();
            let applied = replay.update_priorities(&some, &new);
            let mut expected_applied = 0;
            for (k, p) in some.iter().zip(&new) {
                if replay.is_current(*k) {
                    model.insert(k.slot, f64::from(*p));
                    expected_applied += 1;
                }
            }
            assert_eq!(applied, expected_applied);
        }
        assert_eq!(
            replay.total_priority(),
            model.values().sum::<f64>(),
            "after insert {i}"
        );
    }
    assert_eq!(replay.len(), 100);
    assert_eq!(replay.counters().evictions, 250);
    // An update for an evicted transition is ignored, not applied to the new occupant.
    let old = keys[0];
    let before = replay.total_priority();
    assert_eq!(replay.update_priorities(&[old], &[1000.0]), 0);
    assert_eq!(replay.total_priority(), before);
    assert!(replay.get(old).is_none());
}

#[test]
fn importance_weights_follow_the_formula() {
    let mut replay = PrioritizedReplay::new(ReplayParams {
        beta_anneal_batches: 10,
        ..params(32, 0.6)
    });
    for i in 0..32u16 {
        replay.insert(&transition(0, i, 0.1 + f32::from(i) * 0.37));
    }
    let n = replay.len() as f64;
    let min_p = replay
        .keys()
        .map(|k| replay.probability(k).unwrap())
        .fold(f64::INFINITY, f64::min);
    for round in 0..12 {
        let beta = replay.beta();
        assert!(
            (beta - (0.4 + 0.6 * (f64::from(round) / 10.0).min(1.0))).abs() < 1e-12,
            "round {round}"
        );
        let batch = replay.sample(64).unwrap();
        for (key, w) in batch.keys.iter().zip(&batch.weights) {
            let p = replay.probability(*key).unwrap();
            let expected = (n * p).powf(-beta) / (n * min_p).powf(-beta);
            assert!(
                (f64::from(*w) - expected).abs() < 1e-5,
                "w = {w}, expected {expected}"
            );
        }
    }
}

#[test]
fn new_transitions_get_the_actor_priority_or_the_current_max() {
    let mut replay = PrioritizedReplay::new(params(4, 1.0));
    let a = replay.insert(&transition(0, 0, 2.0));
    let b = replay.insert(&transition(0, 1, f32::NAN));
    assert_eq!(replay.get(b).unwrap().priority, 2.0);
    replay.update_priorities(&[a], &[7.0]);
    // A learner's priority beyond the stated bound (or not a number) is skipped: it
    // cannot take over the sampling or become the max new transitions get.
    for wild in [3.4e38, f32::INFINITY, f32::NAN, -1.0] {
        assert_eq!(replay.update_priorities(&[a], &[wild]), 0);
    }
    let c = replay.insert(&transition(0, 2, 0.0));
    assert_eq!(replay.get(c).unwrap().priority, 7.0);
    let d = replay.insert(&transition(0, 3, 0.5));
    assert_eq!(replay.get(d).unwrap().priority, 0.5);
}

#[test]
fn batches_gather_the_stored_data_and_frames_are_shared() {
    let mut replay = PrioritizedReplay::new(params(100, 0.6));
    for step in 0..40 {
        replay.insert(&transition(1, step, 1.0));
        replay.insert(&transition(2, step, 1.0));
    }
    // Each actor's s' is its next s: 80 transitions, 80 + 2 frames.
    assert_eq!(replay.frames_live(), 82);
    let batch = replay.sample(32).unwrap();
    for i in 0..batch.len() {
        let t = replay.get(batch.keys[i]).unwrap();
        assert_eq!(&batch.obs[i * OBS_BYTES..(i + 1) * OBS_BYTES], &t.obs[..]);
        assert_eq!(
            &batch.next_obs[i * OBS_BYTES..(i + 1) * OBS_BYTES],
            &t.next_obs[..]
        );
        assert_eq!(&batch.next_mask[i * 64..(i + 1) * 64], &t.next_mask.0[..]);
        assert_eq!(batch.actions[i], t.action);
        assert_eq!(batch.rewards[i], t.reward);
        assert_eq!(t.obs[4..6], t.step.to_le_bytes());
    }
    // Evicting everything frees the frames it held (only each actor's last s' stays).
    for step in 40..240 {
        replay.insert(&transition(3, step, 1.0));
    }
    assert_eq!(replay.frames_live(), 100 + 1 + 2);
    assert!(replay.keys().all(|k| replay.get(k).unwrap().actor_id == 3));
}

#[test]
fn an_episode_ends_once_however_many_of_its_transitions_are_terminal() {
    let mut replay = PrioritizedReplay::new(params(64, 0.6));
    let terminal = |actor: u32, episode: u64, step: u16| Transition {
        discount: 0.0,
        episode_id: episode,
        ..transition(actor, step, 1.0)
    };
    // An n = 3 actor ends episode 5 with three transitions of discount 0.
    for step in 10..13 {
        replay.insert(&terminal(1, 5, step));
    }
    replay.insert(&transition(1, 0, 1.0));
    assert_eq!(replay.counters().episodes, 1);
    replay.insert(&terminal(2, 5, 12)); // another actor's episode 5
    replay.insert(&terminal(1, 6, 40));
    assert_eq!(replay.counters().episodes, 3);
    assert_eq!(replay.counters().inserts, 6);
}
