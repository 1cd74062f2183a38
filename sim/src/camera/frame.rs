//! One rendered RGB-D image with its point map and segmentation.

/// A rendered image; every per-pixel array is row-major (row 0 at the top), length
/// `width * height` (times 3 for `rgb`).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// 8-bit RGB, height x width x channel; the colour is averaged over the pixel's
    /// supersamples.
    pub rgb: Vec<u8>,
    /// Metres along the optical axis at the pixel-centre ray's hit; `f32::INFINITY`
    /// where nothing lies within the clip range.
    pub depth: Vec<f32>,
    /// World point where the pixel-centre ray hits a surface (a real surface point,
    /// never a blend); `[NaN; 3]` where it hits nothing.
    pub xyz: Vec<[f32; 3]>,
    /// What the pixel-centre ray hits: the `SceneBox::id`, [`Frame::FLOOR`] or
    /// [`Frame::NOTHING`].
    pub segmentation: Vec<i32>,
}

impl Frame {
    /// Segmentation value of the floor.
    pub const FLOOR: i32 = -1;
    /// Segmentation value where the pixel-centre ray hits nothing within the clip range.
    pub const NOTHING: i32 = -2;
}
