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

/// Byte offset of slot `slot`'s fields in a snapshot of a replay with `actors`
/// entries in its per-actor frame map: header 20, params 56, counters 64, RNG 56,
/// map 8 + 8 per actor, slot count 8, then 568 bytes per slot (frames 4 + 4,
/// generation 8, mask 512, then reward, discount, action, ...).
fn slot_offset(actors: usize, slot: usize) -> usize {
    20 + 56 + 64 + 56 + 8 + 8 * actors + 8 + 568 * slot
}
const REWARD: usize = 528;
const DISCOUNT: usize = 532;
const ACTION: usize = 536;

/// Recomputes the CRC-32 of the body (all but the 20-byte header and the 4-byte sum).
fn fix_crc(bytes: &mut [u8]) {
    let end = bytes.len() - 4;
    let sum = crc32fast::hash(&bytes[20..end]);
    bytes[end..].copy_from_slice(&sum.to_le_bytes());
}

#[test]
fn a_snapshot_with_a_bad_transition_is_refused() {
    let path = temp("poisoned");
    // One actor, so the frame map has one entry; rewards 0.5 * step.
    let mut replay = PrioritizedReplay::new(params());
    for step in 0..6u16 {
        let mut next = [0u8; OBS_BYTES];
        next[0] = step as u8 + 1;
        let mut obs = [0u8; OBS_BYTES];
        obs[0] = step as u8;
        replay.insert(&Transition {
            obs,
            next_obs: next,
            next_mask: WorkspaceMask([0; 64]),
            reward: 0.5 * f32::from(step),
            discount: 1.0,
            priority: 1.0,
            action: 100 + step,
            step,
            actor_id: 9,
            episode_id: 2,
            weight_version: 0,
        });
    }
    replay.write_snapshot(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    // The offsets point where this test thinks they do.
    for slot in 0..6 {
        let at = slot_offset(1, slot);
        let reward = f32::from_le_bytes(good[at + REWARD..at + REWARD + 4].try_into().unwrap());
        let action = u16::from_le_bytes(good[at + ACTION..at + ACTION + 2].try_into().unwrap());
        assert_eq!((reward, action), (0.5 * slot as f32, 100 + slot as u16));
    }
    let mut same = good.clone();
    fix_crc(&mut same);
    assert_eq!(same, good);

    let patches: [(usize, usize, &[u8], &str, &str); 3] = [
        (1, REWARD, &f32::NAN.to_le_bytes(), "reward", "NaN"),
        (3, ACTION, &12288u16.to_le_bytes(), "action", "12288"),
        (4, DISCOUNT, &2.0f32.to_le_bytes(), "discount", "2"),
    ];
    for (slot, field_at, value, field, shown) in patches {
        let mut bytes = good.clone();
        let at = slot_offset(1, slot) + field_at;
        bytes[at..at + value.len()].copy_from_slice(value);
        fix_crc(&mut bytes);
        std::fs::write(&path, &bytes).unwrap();
        let e = PrioritizedReplay::read_snapshot(&path, &params()).unwrap_err();
        let message = e.to_string();
        match e {
            SnapshotError::BadTransition {
                slot: s, ref error, ..
            } => {
                assert_eq!((s, error.field, error.value.as_str()), (slot, field, shown));
                assert_eq!((error.actor_id, error.step), (9, slot as u16));
            }
            other => panic!("{field}: expected BadTransition, got {other}"),
        }
        for part in [
            format!("slot {slot}"),
            format!("{field} = {shown}"),
            "delete the snapshot".into(),
            "older copy".into(),
        ] {
            assert!(message.contains(&part), "{message}");
        }
        // Without the fixed checksum the file is merely corrupt.
        let end = bytes.len() - 4;
        bytes[end..].copy_from_slice(&good[end..]);
        std::fs::write(&path, &bytes).unwrap();
        let e = PrioritizedReplay::read_snapshot(&path, &params()).unwrap_err();
        assert!(matches!(e, SnapshotError::Corrupt { .. }), "{e}");
    }
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
}
