//! Writes an episode for people to look at: the 64 x 64 observation before every
//! decision and after the last as PNG, the full 720 x 1280 frame of the first step as
//! PNG, and the observations as an animated GIF.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::env::UnloadEnv;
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
}

impl EpisodeRecorder {
    /// Files are named `episode{episode:03}_*` inside `dir` (which must exist).
    pub fn new(dir: Option<&Path>, episode: usize) -> Self {
        Self {
            dir: dir.map(Path::to_path_buf),
            episode,
            gif: None,
            frames: 0,
        }
    }

    /// Saves what the env shows now: call after `reset` (also writes the full frame and
    /// starts the GIF) and after every step.
    pub fn record(&mut self, env: &UnloadEnv) -> Result<()> {
        let Some(dir) = &self.dir else { return Ok(()) };
        if self.gif.is_none() {
            let full = env.render_full().context("no scene to render")?;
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
        Ok(())
    }

    /// Completes the GIF.
    pub fn finish(&mut self) -> Result<()> {
        self.gif.take().map_or(Ok(()), EpisodeGif::finish)
    }
}
