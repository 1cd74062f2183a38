//! What a box looks like: its colour and the markings printed on it (tape along the top
//! seam, a label or a print on the front face), in the box's own frame.

use nalgebra::{Point3, Vector3};

/// Width of packing tape (m).
const TAPE_WIDTH: f32 = 0.05;
/// How far the tape runs down the faces at the ends of the seam (m).
const TAPE_FLAP: f32 = 0.06;

/// The surface of a box. The box frame's -x face is its front (towards the robot when
/// the box is not turned), +z its top.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Look {
    /// The cardboard's colour, each channel 0..1.
    pub color: [f32; 3],
    /// Tape of this colour along the top seam (the box's x axis) and down its ends.
    pub tape: Option<[f32; 3]>,
    /// Rectangles printed on the front face: a print and a label, say.
    pub patches: [Option<Patch>; 2],
}

/// A rectangle on the front face (-x) of a box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Patch {
    /// Its colour, each channel 0..1.
    pub color: [f32; 3],
    /// Its centre on the face, (y, z) in the box frame (m).
    pub center: [f32; 2],
    /// Its half width and half height (m).
    pub half: [f32; 2],
}

impl Look {
    /// A plain box of one colour.
    pub fn plain(color: [f32; 3]) -> Self {
        Self {
            color,
            ..Self::default()
        }
    }

    /// Whether every face is the one colour (no need to find where a ray hits it).
    pub fn is_plain(&self) -> bool {
        self.tape.is_none() && self.patches.iter().all(Option::is_none)
    }

    /// The colour at `p` (box frame) on the face with outward normal `normal` (box frame,
    /// one axis) of a box with half extents `half`.
    pub fn color_at(
        &self,
        p: &Point3<f32>,
        normal: &Vector3<f32>,
        half: &Vector3<f32>,
    ) -> [f32; 3] {
        if let Some(tape) = self.tape {
            let on_seam = p.y.abs() <= TAPE_WIDTH / 2.0;
            let top = normal.z > 0.5;
            let end_flap = normal.x.abs() > 0.5 && p.z >= half.z - TAPE_FLAP;
            if on_seam && (top || end_flap) {
                return tape;
            }
        }
        if normal.x < -0.5 {
            for patch in self.patches.iter().flatten() {
                let inside = (p.y - patch.center[0]).abs() <= patch.half[0]
                    && (p.z - patch.center[1]).abs() <= patch.half[1];
                if inside {
                    return patch.color;
                }
            }
        }
        self.color
    }
}
