//! Bad transitions are refused at the door: counted, reported per actor, and the good
//! ones around them kept.

use unload_replay::prioritized_replay::Rejected;
use unload_replay::transition::TransitionError;
use unload_replay::{
    OBS_BYTES, PrioritizedReplay, ReplayConfig, ReplayMetrics, ReplayParams, Transition,
    WorkspaceMask,
};

fn params() -> ReplayParams {
    ReplayParams {
        capacity: 32,
        ..ReplayConfig::default().replay
    }
}

fn transition(actor: u32, step: u16) -> Transition {
    let mut obs = [0u8; OBS_BYTES];
    obs[..2].copy_from_slice(&step.to_le_bytes());
    let mut next_obs = obs;
    next_obs[..2].copy_from_slice(&(step + 1).to_le_bytes());
    Transition {
        obs,
        next_obs,
        next_mask: WorkspaceMask([1; 64]),
        reward: 0.5,
        discount: 1.0,
        priority: 1.0,
        action: 4095,
        step,
        actor_id: actor,
        episode_id: 3,
        weight_version: 1,
    }
}

/// Makes a good transition bad in one field.
type Spoil = fn(&mut Transition);

/// A chunk whose odd steps are each bad in one field; actors 1 and 2 send the bad ones.
fn mixed_chunk() -> Vec<Transition> {
    let mut chunk: Vec<Transition> = (0..12).map(|step| transition(0, step)).collect();
    let bad: [(u32, Spoil); 6] = [
        (1, |t| t.reward = f32::NAN),
        (1, |t| t.action = 3 * 4096),
        (2, |t| t.discount = 2.0),
        (2, |t| t.reward = f32::INFINITY),
        (1, |t| t.priority = -1.0),
        (2, |t| t.discount = f32::NAN),
    ];
    for (k, (actor, spoil)) in bad.into_iter().enumerate() {
        let t = &mut chunk[2 * k + 1];
        t.actor_id = actor;
        spoil(t);
    }
    chunk
}

#[test]
fn insert_all_keeps_the_good_and_counts_the_bad() {
    let mut replay = PrioritizedReplay::new(params());
    let chunk = mixed_chunk();
    replay.insert_all(&chunk);

    assert_eq!(replay.len(), 6);
    let c = replay.counters();
    assert_eq!((c.inserts, c.rejected), (6, 6));
    let kept: Vec<Transition> = replay.keys().map(|k| replay.get(k).unwrap()).collect();
    let expected: Vec<&Transition> = chunk.iter().step_by(2).collect();
    assert_eq!(kept.len(), expected.len());
    for (got, want) in kept.iter().zip(expected) {
        assert_eq!((got.step, got.actor_id, got.obs), (want.step, 0, want.obs));
        assert_eq!((got.reward, got.discount, got.action), (0.5, 1.0, 4095));
    }
    // Sampling only ever sees good transitions.
    let batch = replay.sample(64).unwrap();
    assert!(batch.rewards.iter().all(|r| *r == 0.5));
    assert!(batch.actions.iter().all(|a| *a == 4095));

    let rejections = replay.take_rejections();
    let summary: Vec<(u32, u64, &str, &str)> = rejections
        .iter()
        .map(|r| (r.actor_id, r.count, r.first.field, r.first.value.as_str()))
        .collect();
    assert_eq!(
        summary,
        [(1, 3, "reward", "NaN"), (2, 3, "discount", "2")],
        "{rejections:?}"
    );
    let message = rejections[0].first.to_string();
    for part in ["actor 1", "episode 3", "step 1", "reward = NaN", "finite"] {
        assert!(message.contains(part), "{message}");
    }
    assert!(replay.take_rejections().is_empty(), "taken once");
    assert_eq!(replay.counters().rejected, 6, "the counter stays");
}

#[test]
fn each_bad_field_is_named() {
    let mut replay = PrioritizedReplay::new(params());
    let fields: Vec<&str> = mixed_chunk()
        .iter()
        .filter_map(|t| replay.try_insert(t).err())
        .map(|e| e.field)
        .collect();
    assert_eq!(
        fields,
        [
            "reward", "action", "discount", "reward", "priority", "discount"
        ]
    );
    assert_eq!(replay.len(), 6);
    let mut t = transition(4, 0);
    t.priority = f32::INFINITY;
    let e = t.check().unwrap_err();
    assert_eq!(
        (e.actor_id, e.field, e.value.as_str()),
        (4, "priority", "inf")
    );
    // Finite but beyond the stated bounds (a peer's 3.4e38) is refused too.
    let beyond: [(Spoil, &str); 3] = [
        (|t| t.reward = 3.4e38, "reward"),
        (|t| t.reward = -1001.0, "reward"),
        (|t| t.priority = 3.4e38, "priority"),
    ];
    for (spoil, field) in beyond {
        let mut t = transition(0, 1);
        spoil(&mut t);
        assert_eq!(t.check().unwrap_err().field, field);
    }
    // "No priority given" (NaN or 0) and the extremes of each range are fine.
    let fine: [Spoil; 7] = [
        |t| t.priority = f32::NAN,
        |t| t.priority = 0.0,
        |t| t.priority = unload_types::MAX_PRIORITY,
        |t| t.action = 0,
        |t| t.discount = 0.0,
        |t| t.reward = -unload_types::MAX_ABS_REWARD,
        |t| t.reward = unload_types::MAX_ABS_REWARD,
    ];
    for spoil in fine {
        let mut t = transition(0, 1);
        spoil(&mut t);
        t.check().unwrap();
    }
}

#[test]
#[should_panic(expected = "action = 12288")]
fn insert_panics_on_a_bad_transition() {
    let mut t = transition(0, 0);
    t.action = 3 * 4096;
    PrioritizedReplay::new(params()).insert(&t);
}

#[test]
fn rejections_feed_the_metric() {
    let registry = prometheus::Registry::new();
    let metrics = ReplayMetrics::register(&registry).unwrap();
    let first = TransitionError {
        actor_id: 7,
        episode_id: 0,
        step: 0,
        field: "reward",
        value: "NaN".into(),
        expected: "finite",
    };
    metrics.count_rejected(&Rejected {
        actor_id: 7,
        count: 4,
        first,
    });
    assert_eq!(metrics.rejected.with_label_values(&["7"]).get(), 4);
    let family = registry
        .gather()
        .into_iter()
        .find(|f| f.name() == "replay_rejected_transitions_total")
        .expect("registered");
    let label = &family.get_metric()[0].get_label()[0];
    assert_eq!((label.name(), label.value()), ("actor", "7"));
}
