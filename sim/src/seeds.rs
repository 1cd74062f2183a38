//! Episode seeds: training and held-out evaluation seeds never overlap.
//!
//! A seed with bit 63 clear is a training seed ([`training`] clears it); a seed with bit
//! 63 set is held out. The held-out seeds of each scene family have their own range,
//! the family's stable [`SceneFamily::seed_id`] in bits 56..63: `held_out(family, i)` is
//! `2^63 + seed_id * 2^56 + i`.

use crate::config::SceneFamily;

/// The bit that marks a held-out seed.
pub const HELD_OUT: u64 = 1 << 63;
/// Held-out seeds per family.
const RANGE: u64 = 1 << 56;

/// The training seed made from any 64 bits (bit 63 cleared).
pub fn training(bits: u64) -> u64 {
    bits & !HELD_OUT
}

/// The `i`-th held-out evaluation seed of `family` (`i` taken modulo 2^56).
pub fn held_out(family: SceneFamily, i: u64) -> u64 {
    HELD_OUT | (family.seed_id() * RANGE) | (i % RANGE)
}

/// Whether `seed` is a held-out evaluation seed.
pub fn is_held_out(seed: u64) -> bool {
    seed & HELD_OUT != 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_and_held_out_seeds_are_disjoint_and_families_apart() {
        for bits in [0, 1, u64::MAX, HELD_OUT, 0x1234_5678_9abc_def0] {
            assert!(!is_held_out(training(bits)));
        }
        let mut all: Vec<u64> = SceneFamily::all()
            .iter()
            .flat_map(|&f| [0, 1, RANGE - 1, RANGE].map(|i| held_out(f, i)))
            .collect();
        assert!(all.iter().all(|&s| is_held_out(s)));
        all.sort();
        all.dedup();
        // Index RANGE wraps to 0, so each family has 3 distinct seeds of the 4.
        assert_eq!(all.len(), 3 * SceneFamily::all().len());
    }

    #[test]
    fn held_out_seeds_keep_their_published_values() {
        for (family, first) in [
            (SceneFamily::PAPER, 0x8000_0000_0000_0000),
            (SceneFamily::MIXED, 0x8100_0000_0000_0000),
            (SceneFamily::MESSY, 0x8200_0000_0000_0000),
            (SceneFamily::BLEND, 0x8300_0000_0000_0000),
        ] {
            assert_eq!(held_out(family, 0), first, "{family:?}");
            assert_eq!(held_out(family, 7), first + 7, "{family:?}");
        }
    }
}
