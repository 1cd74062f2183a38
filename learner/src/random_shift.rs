//! DrQ's random shift (Kostrikov et al., 2021): every sampled image moves by up to `pad`
//! pixels along each axis, its border pixels repeated into the space it leaves, a fresh
//! draw per image and per update. The action is a pixel of s, so it moves with s (an
//! image whose draw would push the action out of the frame is not moved); the W_I mask
//! of s' moves with s', so the masked target still reads the pixels it shows.

use rand::Rng;
use unload_networks::config::MAX_SHIFT;
use unload_types::transition::{MASK_WORDS, NUM_ACTIONS, OBS_BYTES, OBS_CHANNELS, OBS_SIDE};
use unload_types::{Batch, mask_bit};

/// `batch` with each image of s and s' moved by a uniform draw in -pad..=pad along each
/// axis (see the module docs); `pad` = 0, or a batch whose arrays do not match its
/// length (which the learner then refuses with an error), returns it unchanged.
pub fn random_shift<R: Rng + ?Sized>(batch: &Batch, pad: usize, rng: &mut R) -> Batch {
    let mut out = batch.clone();
    let n = batch.len();
    let sized = batch.obs.len() == n * OBS_BYTES
        && batch.next_obs.len() == n * OBS_BYTES
        && batch.next_mask.len() == n * MASK_WORDS;
    if pad == 0 || !sized {
        return out;
    }
    let pad = pad.min(MAX_SHIFT) as i64;
    let mut draw = || (rng.random_range(-pad..=pad), rng.random_range(-pad..=pad));
    for item in 0..batch.len() {
        let image = item * OBS_BYTES..(item + 1) * OBS_BYTES;
        let action = usize::from(batch.actions[item]);
        let (channel, pixel) = (action / NUM_ACTIONS, action % NUM_ACTIONS);
        let (du, dv) = draw();
        let u = (pixel % OBS_SIDE) as i64 + du;
        let v = (pixel / OBS_SIDE) as i64 + dv;
        let side = OBS_SIDE as i64;
        if (0..side).contains(&u) && (0..side).contains(&v) {
            shift_image(
                &batch.obs[image.clone()],
                &mut out.obs[image.clone()],
                du,
                dv,
            );
            out.actions[item] = (channel * NUM_ACTIONS + (v * side + u) as usize) as u16;
        }
        let (du, dv) = draw();
        shift_image(
            &batch.next_obs[image.clone()],
            &mut out.next_obs[image],
            du,
            dv,
        );
        let words = item * MASK_WORDS..(item + 1) * MASK_WORDS;
        shift_mask(
            &batch.next_mask[words.clone()],
            &mut out.next_mask[words],
            du,
            dv,
        );
    }
    out
}

/// The source pixel that lands on `(u, v)` after a shift by `(du, dv)`, border repeated.
fn source(u: usize, v: usize, du: i64, dv: i64) -> usize {
    let last = OBS_SIDE as i64 - 1;
    let su = (u as i64 - du).clamp(0, last) as usize;
    let sv = (v as i64 - dv).clamp(0, last) as usize;
    sv * OBS_SIDE + su
}

/// One HWC frame (all its channels) moved by `(du, dv)`.
fn shift_image(from: &[u8], to: &mut [u8], du: i64, dv: i64) {
    for v in 0..OBS_SIDE {
        for u in 0..OBS_SIDE {
            let c = OBS_CHANNELS;
            let (s, d) = (c * source(u, v, du, dv), c * (v * OBS_SIDE + u));
            to[d..d + c].copy_from_slice(&from[s..s + c]);
        }
    }
}

/// One mask (a bit per pixel) moved by `(du, dv)`.
fn shift_mask(from: &[u64], to: &mut [u64], du: i64, dv: i64) {
    to.fill(0);
    for v in 0..OBS_SIDE {
        for u in 0..OBS_SIDE {
            if mask_bit(from, source(u, v, du, dv)) {
                let d = v * OBS_SIDE + u;
                to[d / 64] |= 1 << (d % 64);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// `n` transitions of random images, actions on channel `item % 3` and random masks.
    fn batch(n: usize, rng: &mut ChaCha8Rng) -> Batch {
        let mut bytes = |len: usize| (0..len).map(|_| rng.random::<u8>()).collect::<Vec<_>>();
        let (obs, next_obs) = (bytes(n * OBS_BYTES), bytes(n * OBS_BYTES));
        let actions = (0..n)
            .map(|i| ((i % 3) * NUM_ACTIONS + (i * 997) % NUM_ACTIONS) as u16)
            .collect();
        let next_mask = (0..n * MASK_WORDS).map(|_| rng.random::<u64>()).collect();
        Batch {
            obs,
            next_obs,
            next_mask,
            actions,
            rewards: vec![1.0; n],
            discounts: vec![0.2; n],
            weights: vec![1.0; n],
            ..Batch::default()
        }
    }

    fn pixel_bytes(images: &[u8], item: usize, pixel: usize) -> &[u8] {
        let at = item * OBS_BYTES + OBS_CHANNELS * pixel;
        &images[at..at + OBS_CHANNELS]
    }

    #[test]
    fn the_action_keeps_pointing_at_what_it_saw_and_the_mask_moves_with_s_next() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let before = batch(64, &mut rng);
        let after = random_shift(&before, 4, &mut rng);
        let mut moved = 0;
        for item in 0..before.len() {
            let (a, b) = (
                usize::from(before.actions[item]),
                usize::from(after.actions[item]),
            );
            assert_eq!(a / NUM_ACTIONS, b / NUM_ACTIONS, "the channel stays");
            let (pa, pb) = (a % NUM_ACTIONS, b % NUM_ACTIONS);
            let (du, dv) = (
                (pb % OBS_SIDE) as i64 - (pa % OBS_SIDE) as i64,
                (pb / OBS_SIDE) as i64 - (pa / OBS_SIDE) as i64,
            );
            assert!(du.abs() <= 4 && dv.abs() <= 4, "moved by ({du}, {dv})");
            moved += usize::from(pa != pb);
            assert_eq!(
                pixel_bytes(&after.obs, item, pb),
                pixel_bytes(&before.obs, item, pa)
            );
            // s' moved by its own draw: find it from the image, then check the mask.
            let found = (-4i64..=4)
                .flat_map(|u| (-4i64..=4).map(move |v| (u, v)))
                .filter(|&(du, dv)| {
                    (0..NUM_ACTIONS).step_by(37).all(|p| {
                        let s = source(p % OBS_SIDE, p / OBS_SIDE, du, dv);
                        pixel_bytes(&after.next_obs, item, p)
                            == pixel_bytes(&before.next_obs, item, s)
                    })
                })
                .collect::<Vec<_>>();
            let &[(du, dv)] = found.as_slice() else {
                panic!("item {item}: s' moved by none or several of the shifts: {found:?}");
            };
            for p in 0..NUM_ACTIONS {
                let s = source(p % OBS_SIDE, p / OBS_SIDE, du, dv);
                let bit =
                    |words: &[u64], i: usize| unload_types::mask_bit(words, item * NUM_ACTIONS + i);
                assert_eq!(bit(&after.next_mask, p), bit(&before.next_mask, s));
            }
        }
        assert!(moved > 32, "only {moved} of 64 actions moved");
        assert_eq!(after.rewards, before.rewards);
    }

    #[test]
    fn no_shift_and_a_malformed_batch_leave_the_batch_as_it_was() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let before = batch(4, &mut rng);
        assert_eq!(random_shift(&before, 0, &mut rng), before);
        let mut short = before.clone();
        short.next_obs.truncate(OBS_BYTES);
        assert_eq!(random_shift(&short, 4, &mut rng), short);
    }
}
