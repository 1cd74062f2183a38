//! Snapshots: identical round trip, and clear errors for bad files.

use std::path::PathBuf;

use unload_replay::{
    OBS_BYTES, PrioritizedReplay, ReplayConfig, ReplayParams, SnapshotError, Transition,
    WorkspaceMask,
};

fn params() -> ReplayParams {
    ReplayParams {
        capacity: 50,
        ..ReplayConfig::default().replay
    }
}

fn filled() -> PrioritizedReplay {
    let mut replay = PrioritizedReplay::new(params());
    for i in 0..80u16 {
        let mut obs = [0u8; OBS_BYTES];
        obs[0] = i as u8;
        obs[7] = (i % 3) as u8;
        let mut next = obs;
        next[0] = i as u8 + 1;
        replay.insert(&Transition {
            obs: if i % 5 == 0 { [9; OBS_BYTES] } else { obs },
            next_obs: next,
            next_mask: WorkspaceMask([u64::from(i) * 31; 64]),
            reward: f32::from(i) / 7.0,
            discount: if i % 10 == 9 { 0.0 } else { 1.0 },
            priority: f32::from(i % 4),
            action: i * 13,
            step: i,
            actor_id: u32::from(i % 3),
            episode_id: u64::from(i / 10),
            weight_version: 5,
        });
    }
    let batch = replay.sample(16).unwrap();
    let priorities: Vec<f32> = (0..16).map(|i| i as f32 * 0.25).collect();
    replay.update_priorities(&batch.keys, &priorities);
    replay
}

fn temp(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("unload-replay-snap-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("replay.snapshot")
}

#[test]
fn round_trip_gives_an_identical_replay() {
    let path = temp("round-trip");
    let mut original = filled();
    let bytes = original.write_snapshot(&path).unwrap();
    assert_eq!(bytes, std::fs::metadata(&path).unwrap().len());
    let mut restored = PrioritizedReplay::read_snapshot(&path, &params()).unwrap();
    assert_eq!(restored.len(), original.len());
    assert_eq!(restored.counters(), original.counters());
    assert_eq!(restored.total_priority(), original.total_priority());
    assert_eq!(restored.frames_live(), original.frames_live());
    let keys: Vec<_> = original.keys().collect();
    assert_eq!(restored.keys().collect::<Vec<_>>(), keys);
    for k in &keys {
        assert_eq!(restored.get(*k), original.get(*k));
    }
    // Same RNG state and priorities: the next batches are the same.
    for _ in 0..3 {
        assert_eq!(restored.sample(32), original.sample(32));
    }
    // And both keep evolving identically (free lists, per-actor frames).
    let t = original.get(keys[3]).unwrap();
    assert_eq!(restored.insert(&t), original.insert(&t));
    assert_eq!(restored.frames_live(), original.frames_live());
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn snapshot_of_a_clone_is_isolated_from_later_inserts() {
    let path = temp("clone");
    let mut replay = filled();
    let copy = replay.clone();
    let expected: Vec<_> = copy.keys().map(|k| copy.get(k)).collect();
    let t = replay.get(replay.keys().next().unwrap()).unwrap();
    for _ in 0..60 {
        replay.insert(&t);
    }
    copy.write_snapshot(&path).unwrap();
    let restored = PrioritizedReplay::read_snapshot(&path, &params()).unwrap();
    assert_eq!(
        restored.keys().map(|k| restored.get(k)).collect::<Vec<_>>(),
        expected
    );
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}

#[test]
fn bad_files_give_errors() {
    let path = temp("bad");
    filled().write_snapshot(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let read = |bytes: &[u8]| {
        std::fs::write(&path, bytes).unwrap();
        PrioritizedReplay::read_snapshot(&path, &params()).unwrap_err()
    };

    let mut version = good.clone();
    version[8] = 99;
    assert!(matches!(
        read(&version),
        SnapshotError::WrongVersion { found: 99, .. }
    ));

    for len in [0, 5, 20, good.len() / 2, good.len() - 1] {
        let e = read(&good[..len]);
        assert!(
            matches!(e, SnapshotError::Truncated { .. }),
            "length {len}: {e}"
        );
    }

    for at in [30, 200, good.len() / 2, good.len() - 10, good.len() - 2] {
        let mut flipped = good.clone();
        flipped[at] ^= 0x40;
        let e = read(&flipped);
        assert!(matches!(e, SnapshotError::Corrupt { .. }), "byte {at}: {e}");
    }

    let mut longer = good.clone();
    longer.push(0);
    assert!(matches!(read(&longer), SnapshotError::Corrupt { .. }));

    let e = read(b"not a snapshot at all, just some text");
    assert!(matches!(e, SnapshotError::NotASnapshot { .. }), "{e}");

    std::fs::write(&path, &good).unwrap();
    let other = ReplayParams {
        capacity: 51,
        ..params()
    };
    let e = PrioritizedReplay::read_snapshot(&path, &other).unwrap_err();
    assert!(matches!(e, SnapshotError::Mismatch { .. }), "{e}");
    assert!(e.to_string().contains("replay.capacity"), "{e}");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}
