//! The frame the networks see and the replay stores: each pixel's colour and the height
//! of the point it sees, one byte each ([`unload_types::OBS_CHANNELS`]).

use super::types::Observation;
use anyhow::ensure;
use unload_types::{NUM_ACTIONS, OBS_BYTES, OBS_CHANNELS};

/// Height above the floor of one step of a frame's height byte (m): 1 cm, so 255 steps
/// reach 2.55 m, above every wall and heap of the scene families.
pub const HEIGHT_STEP_M: f32 = 0.01;

impl Observation {
    /// The frame, HWC: red, green, blue, then the height of the pixel's point in
    /// [`HEIGHT_STEP_M`] steps (rounded, clamped to 0..=255; 0 where the pixel sees
    /// nothing). An observation whose arrays are not one 64 x 64 image is an error.
    pub fn frame(&self) -> anyhow::Result<[u8; OBS_BYTES]> {
        ensure!(
            self.rgb.len() == 3 * NUM_ACTIONS && self.xyz.len() == 3 * NUM_ACTIONS,
            "observation has {} colour bytes and {} point values, expected {} of each",
            self.rgb.len(),
            self.xyz.len(),
            3 * NUM_ACTIONS
        );
        let mut frame = [0u8; OBS_BYTES];
        let pixels = frame.chunks_exact_mut(OBS_CHANNELS);
        for ((out, rgb), point) in pixels
            .zip(self.rgb.chunks_exact(3))
            .zip(self.xyz.chunks_exact(3))
        {
            out[..3].copy_from_slice(rgb);
            out[3] = height_byte(point[2]);
        }
        Ok(frame)
    }
}

/// `z` (m) in [`HEIGHT_STEP_M`] steps; NaN (nothing seen) is 0.
fn height_byte(z: f32) -> u8 {
    if z.is_finite() {
        (z / HEIGHT_STEP_M).round().clamp(0.0, 255.0) as u8
    } else {
        0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heights_are_centimetres_clamped_and_nothing_is_zero() {
        assert_eq!(height_byte(0.0), 0);
        assert_eq!(height_byte(1.234), 123);
        assert_eq!(height_byte(-0.2), 0);
        assert_eq!(height_byte(9.0), 255);
        assert_eq!(height_byte(f32::NAN), 0);
    }
}
