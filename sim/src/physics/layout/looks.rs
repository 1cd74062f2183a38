//! Carton appearance: kraft shades, white or printed board, tape along the top seam and a
//! shipping label, each drawn per carton from the episode's generator.

use crate::camera::{Look, Patch};
use crate::config::SceneConfig;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Brown packing tape.
const TAPE: [f32; 3] = [0.62, 0.45, 0.24];
/// Off-white board and label paper.
const WHITE: [f32; 3] = [0.9, 0.9, 0.87];
/// Print colours of printed cartons: red, blue, green, black.
const PRINTS: [[f32; 3]; 4] = [
    [0.7, 0.12, 0.1],
    [0.12, 0.25, 0.6],
    [0.15, 0.5, 0.2],
    [0.08, 0.08, 0.08],
];

/// The look of a carton whose front face is `width` (box y) by `height` (box z).
pub(super) fn carton_look(
    scene: &SceneConfig,
    rng: &mut ChaCha8Rng,
    width: f32,
    height: f32,
) -> Look {
    let c = &scene.cartons;
    let p = &scene.parcel;
    let kraft = |rng: &mut ChaCha8Rng| {
        let shade = rng.random_range(p.shade[0]..=p.shade[1]);
        p.base_rgb.map(|v| (shade * v / 255.0).clamp(0.0, 1.0))
    };
    let class: f32 = rng.random();
    let mut look = Look::plain(if class < c.white { WHITE } else { kraft(rng) });
    let printed = class >= c.white && class < c.white + c.printed;
    let patch = |rng: &mut ChaCha8Rng, color, half: [f32; 2]| {
        let half = [half[0].min(width * 0.45), half[1].min(height * 0.45)];
        let room = [width / 2.0 - half[0], height / 2.0 - half[1]];
        Patch {
            color,
            center: [
                rng.random_range(-room[0]..=room[0]),
                rng.random_range(-room[1]..=room[1]),
            ],
            half,
        }
    };
    if printed {
        let color = PRINTS[rng.random_range(0..PRINTS.len())];
        look.patches[1] = Some(patch(rng, color, [width * 0.3, height * 0.2]));
    }
    if rng.random::<f32>() < c.tape {
        look.tape = Some(TAPE);
    }
    if rng.random::<f32>() < c.label {
        // The label is stuck on top of the print.
        look.patches[0] = Some(patch(rng, WHITE, [0.05, 0.035]));
    }
    look
}
