//! Writes an episode for people to look at: the 64 x 64 observation before every
//! decision and after the last as PNG, the full 720 x 1280 frame of the first step as
//! PNG, every pick that touched a parcel as the full frame before it with the pad drawn
//! where it pressed (cups that sealed green, the others red), and the observations as an
//! animated GIF.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::camera::Frame;
use crate::env::UnloadEnv;
use crate::pick_picture::pick_picture;
use crate::recording::{EpisodeGif, save_png};

/// Frames per second of the saved episode GIFs.
const GIF_FPS: u32 = 2;

/// Records one episode into a directory; a recorder without a directory does nothing,
/// so callers need no branch for "no --save-frames".
pub struct EpisodeRecorder {
    dir: Option<PathBuf>,
    episode: usize,
    gif: Option<EpisodeGif>,
    frames: usize,
    /// The full frame of the scene the next decision is taken in.
    before: Option<Frame>,
}

impl EpisodeRecorder {
    /// Files are named `episode{episode:03}_*` inside `dir` (which must exist).
    pub fn new(dir: Option<&Path>, episode: usize) -> Self {
        Self {
            dir: dir.map(Path::to_path_buf),
            episode,
            gif: None,
            frames: 0,
            before: None,
        }
    }

    /// Saves what the env shows now: call after `reset` (also writes the full frame and
    /// starts the GIF) and after every step.
    pub fn record(&mut self, env: &UnloadEnv) -> Result<()> {
        let Some(dir) = &self.dir else { return Ok(()) };
        let full = env.render_full().context("no scene to render")?;
        if let (Some(before), Some((approach, contact)), Some(scene)) =
            (self.before.take(), env.last_contact(), env.scene())
        {
            let picture = pick_picture(before, env.camera(), scene.grip().pad(), contact);
            save_png(
                &dir.join(format!(
                    "episode{:03}_pick{:03}_{approach}.png",
                    self.episode,
                    self.frames - 1
                )),
                &picture,
            )?;
        }
        if self.gif.is_none() {
            save_png(
                &dir.join(format!("episode{:03}_full.png", self.episode)),
                &full,
            )?;
            self.gif = Some(EpisodeGif::create(
                &dir.join(format!("episode{:03}.gif", self.episode)),
                GIF_FPS,
            )?);
        }
        let frame = env.frame().context("no observation to save")?;
        save_png(
            &dir.join(format!(
                "episode{:03}_obs{:03}.png",
                self.episode, self.frames
            )),
            frame,
        )?;
        if let Some(gif) = &mut self.gif {
            gif.push(frame)?;
        }
        self.frames += 1;
        self.before = Some(full);
        Ok(())
    }

    /// Completes the GIF.
    pub fn finish(&mut self) -> Result<()> {
        self.gif.take().map_or(Ok(()), EpisodeGif::finish)
    }
}
