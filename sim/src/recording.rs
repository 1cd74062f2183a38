//! Writing camera frames to disk: PNG pictures and animated GIF episodes.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail, ensure};
use image::{ImageBuffer, Luma, RgbImage};

use crate::camera::Frame;

/// GIF frames are enlarged (nearest neighbour, whole factors) to at least this many
/// pixels on their longer side, so a 64 x 64 observation is viewable (x4).
const GIF_MIN_SIDE: usize = 256;

/// NeuQuant speed for the GIF palette (1 = best, 30 = fastest).
const GIF_QUANTIZER_SPEED: i32 = 10;

/// What to check when a file cannot be written.
const WRITE_HINT: &str =
    "check that the directory exists and is writable and that the disk is not full";

/// Writes the frame's colour image as an 8-bit RGB PNG.
pub fn save_png(path: &Path, frame: &Frame) -> Result<()> {
    check_rgb(frame)?;
    let image = RgbImage::from_raw(frame.width as u32, frame.height as u32, frame.rgb.clone())
        .context("frame size does not fit a PNG")?;
    image
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("cannot write PNG {}: {WRITE_HINT}", path.display()))
}

/// Writes the frame's depth as a 16-bit grey PNG in millimetres (0 = nothing seen, depths
/// beyond 65.535 m saturate).
pub fn save_depth_png(path: &Path, frame: &Frame) -> Result<()> {
    ensure!(
        frame.depth.len() == frame.width * frame.height,
        "frame has {} depth values for {} x {} pixels",
        frame.depth.len(),
        frame.width,
        frame.height
    );
    let millimetres = frame
        .depth
        .iter()
        .map(|&d| {
            if d.is_finite() {
                (d * 1e3).round() as u16
            } else {
                0
            }
        })
        .collect();
    let image: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(frame.width as u32, frame.height as u32, millimetres)
            .context("frame size does not fit a PNG")?;
    image
        .save_with_format(path, image::ImageFormat::Png)
        .with_context(|| format!("cannot write depth PNG {}: {WRITE_HINT}", path.display()))
}

/// An animated GIF being written frame by frame; looping, frames enlarged with nearest
/// neighbour to at least 256 px on their longer side.
pub struct EpisodeGif {
    path: PathBuf,
    /// Centiseconds each frame is shown.
    delay: u16,
    state: GifState,
}

enum GifState {
    /// File open, size not known until the first frame.
    Opened(BufWriter<File>),
    /// Writing frames of `width x height` (before enlarging), enlarged `scale` times.
    Writing {
        encoder: gif::Encoder<BufWriter<File>>,
        width: usize,
        height: usize,
        scale: usize,
    },
    /// Starting the GIF failed; nothing more can be written.
    Failed,
}

/// Writes the GIF header sized for `first` enlarged, and the looping flag.
fn start_gif(file: BufWriter<File>, first: &Frame) -> Result<GifState> {
    let scale = GIF_MIN_SIDE.div_ceil(first.width.max(first.height));
    let side = |n: usize| u16::try_from(n * scale);
    let (Ok(w), Ok(h)) = (side(first.width), side(first.height)) else {
        bail!(
            "a {} x {} frame is too large for GIF",
            first.width,
            first.height
        );
    };
    let mut encoder = gif::Encoder::new(file, w, h, &[])
        .with_context(|| format!("cannot write: {WRITE_HINT}"))?;
    encoder
        .set_repeat(gif::Repeat::Infinite)
        .with_context(|| format!("cannot write: {WRITE_HINT}"))?;
    Ok(GifState::Writing {
        encoder,
        width: first.width,
        height: first.height,
        scale,
    })
}

impl EpisodeGif {
    /// Creates (or truncates) the GIF file at `path`, to be shown at `frames_per_second`.
    pub fn create(path: &Path, frames_per_second: u32) -> Result<Self> {
        ensure!(
            (1..=100).contains(&frames_per_second),
            "GIF {}: frames_per_second = {frames_per_second} must be 1..=100",
            path.display()
        );
        let file = File::create(path)
            .with_context(|| format!("cannot create GIF {}: {WRITE_HINT}", path.display()))?;
        Ok(Self {
            path: path.to_path_buf(),
            delay: (100.0 / frames_per_second as f32).round() as u16,
            state: GifState::Opened(BufWriter::new(file)),
        })
    }

    /// Appends one frame; every frame must have the size of the first.
    pub fn push(&mut self, frame: &Frame) -> Result<()> {
        check_rgb(frame)?;
        let path = self.path.display();
        if let GifState::Opened(_) = self.state {
            // Left as `Failed` if the GIF cannot be started.
            let GifState::Opened(file) = std::mem::replace(&mut self.state, GifState::Failed)
            else {
                unreachable!("matched just above")
            };
            self.state = start_gif(file, frame).with_context(|| format!("GIF {path}"))?;
        }
        let GifState::Writing {
            encoder,
            width,
            height,
            scale,
        } = &mut self.state
        else {
            bail!("GIF {path}: an earlier write failed; create the GIF again");
        };
        ensure!(
            (frame.width, frame.height) == (*width, *height),
            "GIF {path}: frame is {} x {} but the GIF's first frame was {width} x {height}; \
             push frames of one size",
            frame.width,
            frame.height
        );
        let pixels = upscale(frame, *scale);
        let (w, h) = (
            (frame.width * *scale) as u16,
            (frame.height * *scale) as u16,
        );
        let mut gif_frame = gif::Frame::from_rgb_speed(w, h, &pixels, GIF_QUANTIZER_SPEED);
        gif_frame.delay = self.delay;
        encoder
            .write_frame(&gif_frame)
            .with_context(|| format!("cannot write GIF {path}: {WRITE_HINT}"))
    }

    /// Ends the GIF and flushes it to disk; a GIF without frames is an error.
    pub fn finish(self) -> Result<()> {
        let path = self.path.display();
        let encoder = match self.state {
            GifState::Writing { encoder, .. } => encoder,
            GifState::Opened(_) => bail!("GIF {path}: no frames were pushed, nothing to write"),
            GifState::Failed => bail!("GIF {path}: an earlier write failed; create it again"),
        };
        let mut file = encoder
            .into_inner()
            .with_context(|| format!("cannot finish GIF {path}: {WRITE_HINT}"))?;
        std::io::Write::flush(&mut file)
            .with_context(|| format!("cannot finish GIF {path}: {WRITE_HINT}"))
    }
}

/// The frame's colour image must hold `width * height` RGB pixels.
fn check_rgb(frame: &Frame) -> Result<()> {
    ensure!(
        frame.width > 0 && frame.height > 0 && frame.rgb.len() == 3 * frame.width * frame.height,
        "frame has {} colour bytes for {} x {} RGB pixels",
        frame.rgb.len(),
        frame.width,
        frame.height
    );
    Ok(())
}

/// The frame's RGB enlarged `scale` times with nearest neighbour.
fn upscale(frame: &Frame, scale: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(frame.rgb.len() * scale * scale);
    for row in frame.rgb.chunks_exact(3 * frame.width) {
        let wide: Vec<u8> = row
            .chunks_exact(3)
            .flat_map(|px| std::iter::repeat_n(px, scale).flatten().copied())
            .collect();
        for _ in 0..scale {
            out.extend_from_slice(&wide);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use image::AnimationDecoder;
    use image::codecs::gif::GifDecoder;

    use super::*;

    /// A fresh scratch directory for one test.
    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!(
            "unload-sim-recording-{}-{name}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn gradient(width: usize, height: usize, shift: u8) -> Frame {
        let n = width * height;
        Frame {
            width,
            height,
            rgb: (0..3 * n).map(|i| (i % 251) as u8 ^ shift).collect(),
            depth: (0..n)
                .map(|i| {
                    if i % 7 == 0 {
                        f32::INFINITY
                    } else {
                        0.6 + i as f32 * 1e-3
                    }
                })
                .collect(),
            xyz: vec![[0.0; 3]; n],
            segmentation: vec![Frame::FLOOR; n],
        }
    }

    #[test]
    fn png_round_trips() {
        let dir = scratch("png");
        let frame = gradient(64, 48, 0);
        save_png(&dir.join("rgb.png"), &frame).unwrap();
        let image = image::open(dir.join("rgb.png")).unwrap().to_rgb8();
        assert_eq!((image.width(), image.height()), (64, 48));
        assert_eq!(image.into_raw(), frame.rgb);

        save_depth_png(&dir.join("depth.png"), &frame).unwrap();
        let depth = image::open(dir.join("depth.png")).unwrap().to_luma16();
        assert_eq!(depth.get_pixel(0, 0).0[0], 0);
        assert_eq!(depth.get_pixel(1, 0).0[0], 601);
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn gif_has_every_frame_enlarged() {
        let dir = scratch("gif");
        let path = dir.join("episode.gif");
        let mut gif = EpisodeGif::create(&path, 4).unwrap();
        for shift in 0..3 {
            gif.push(&gradient(64, 64, shift * 40)).unwrap();
        }
        let err = gif.push(&gradient(32, 64, 0)).unwrap_err();
        assert!(format!("{err:#}").contains("one size"), "{err:#}");
        gif.finish().unwrap();
        let decoder = GifDecoder::new(std::io::BufReader::new(File::open(&path).unwrap())).unwrap();
        let frames = decoder.into_frames().collect_frames().unwrap();
        assert_eq!(frames.len(), 3);
        assert_eq!(frames[0].buffer().dimensions(), (256, 256));
        assert_eq!(frames[0].delay().numer_denom_ms(), (250, 1));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn bad_paths_and_frames_are_errors() {
        let missing = Path::new("/nonexistent-unload-dir/frame.png");
        let err = save_png(missing, &gradient(4, 4, 0)).unwrap_err();
        assert!(
            format!("{err:#}").contains("/nonexistent-unload-dir/frame.png"),
            "{err:#}"
        );
        assert!(save_depth_png(missing, &gradient(4, 4, 0)).is_err());
        let gif = Path::new("/nonexistent-unload-dir/episode.gif");
        let err = EpisodeGif::create(gif, 4).err().unwrap();
        assert!(format!("{err:#}").contains("directory exists"), "{err:#}");

        let dir = scratch("bad");
        let mut short = gradient(4, 4, 0);
        short.rgb.pop();
        assert!(save_png(&dir.join("short.png"), &short).is_err());
        let empty = EpisodeGif::create(&dir.join("empty.gif"), 4).unwrap();
        assert!(empty.finish().is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }
}
