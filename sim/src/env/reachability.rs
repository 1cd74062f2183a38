//! The reachability map: for every pixel of the current observation whose point lies on
//! a parcel's front face inside W_I, whether the front pick's whole path can be planned
//! from where the arm stands, and why not; and how many of the tool's cups would seal
//! on the face with the tool aimed there.

use super::{OBS_SIDE, UnloadEnv};
use crate::planner::PickAxis;
use anyhow::{Context, Result, bail};
use nalgebra::Point3;
use rapier3d::math::{Pose, Vector};
use std::collections::BTreeMap;
use std::path::Path;

/// Pixels whose point lies within this of its parcel's front face (smallest x) are on it (m).
const FACE_TOLERANCE: f32 = 0.005;

/// Each map pixel is drawn as a square of this many image pixels.
const PNG_SCALE: u32 = 4;

/// What the map says about one pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reach {
    /// Not a front-face point inside W_I: no verdict.
    NotFace,
    /// The whole pick path plans.
    Pickable,
    /// The planner's reason why not.
    Unreachable(String),
}

/// One verdict per observation pixel, row-major (index v * 64 + u).
#[derive(Debug, Clone, PartialEq)]
pub struct ReachMap {
    /// The verdicts.
    pub pixels: Vec<Reach>,
    /// Cups of the episode's tool that seal with a front pick aimed at each pixel (0 off
    /// the faces).
    pub sealed: Vec<usize>,
    /// Cups of the tool.
    pub cups: usize,
}

impl ReachMap {
    /// Front-face pixels, and how many of them fail for each reason.
    pub fn counts(&self) -> (usize, usize, BTreeMap<String, usize>) {
        let mut reasons = BTreeMap::new();
        let (mut faces, mut pickable) = (0, 0);
        for reach in &self.pixels {
            match reach {
                Reach::NotFace => continue,
                Reach::Pickable => pickable += 1,
                Reach::Unreachable(why) => *reasons.entry(why.clone()).or_default() += 1,
            }
            faces += 1;
        }
        (faces, pickable, reasons)
    }

    /// Pickable pixels where at least one cup seals, and where every cup does.
    pub fn sealing(&self) -> (usize, usize) {
        let pickable = || {
            self.pixels
                .iter()
                .zip(&self.sealed)
                .filter(|(r, _)| **r == Reach::Pickable)
        };
        (
            pickable().filter(|(_, n)| **n > 0).count(),
            pickable().filter(|(_, n)| **n == self.cups).count(),
        )
    }

    /// Writes the map as a PNG, each pixel a 4 x 4 square: pickable from yellow (one cup
    /// seals) to green (all do), purple where the path plans but no cup seals; red not
    /// pickable (orange when a link would go below the floor), grey no verdict.
    pub fn save_png(&self, path: &Path) -> Result<()> {
        if self.pixels.len() != OBS_SIDE * OBS_SIDE {
            bail!(
                "a reachability map has {} pixels, expected {}",
                self.pixels.len(),
                OBS_SIDE * OBS_SIDE
            );
        }
        let side = OBS_SIDE as u32 * PNG_SCALE;
        let image = image::RgbImage::from_fn(side, side, |x, y| {
            let i = (y / PNG_SCALE) as usize * OBS_SIDE + (x / PNG_SCALE) as usize;
            let share = self.sealed[i] as f32 / self.cups.max(1) as f32;
            image::Rgb(match &self.pixels[i] {
                Reach::NotFace => [60, 60, 60],
                Reach::Pickable if self.sealed[i] == 0 => [150, 60, 200],
                Reach::Pickable => [(230.0 * (1.0 - share) + 40.0) as u8, 200, 40],
                Reach::Unreachable(why) if why.contains("below the floor") => [240, 150, 30],
                Reach::Unreachable(_) => [220, 40, 40],
            })
        });
        image
            .save_with_format(path, image::ImageFormat::Png)
            .with_context(|| format!("cannot write the reachability map {}", path.display()))
    }
}

impl UnloadEnv {
    /// The reachability map of the current observation, planned from the arm's current
    /// state in the current scene (nothing moves). Fails before the first reset.
    pub fn reach_map(&mut self) -> Result<ReachMap> {
        let front_pick = PickAxis::front(&self.config().robot.planner);
        let (Some(scene), Some(observation)) = (self.scene.as_ref(), self.observation.as_ref())
        else {
            bail!("no episode is running: call reset first");
        };
        let point = |i: usize| [0, 1, 2].map(|k| observation.xyz[3 * i + k]);
        let sealed = (0..OBS_SIDE * OBS_SIDE)
            .map(|i| {
                let id = observation.segmentation[i];
                let tool = Pose::from_translation(Vector::from(point(i)));
                u32::try_from(id)
                    .ok()
                    .and_then(|id| scene.seal_preview(id, &tool))
                    .map_or(0, |hold| hold.cups.len())
            })
            .collect();
        let pixels = (0..OBS_SIDE * OBS_SIDE)
            .map(|i| {
                let p = [0, 1, 2].map(|k| observation.xyz[3 * i + k]);
                let id = observation.segmentation[i];
                let front = scene
                    .parcels()
                    .iter()
                    .find(|parcel| parcel.id as i32 == id)
                    .map(|parcel| scene.aabb(parcel).min.x);
                let on_face = front.is_some_and(|x| p[0] - x <= FACE_TOLERANCE);
                if !on_face || !self.workspace.contains(p) {
                    return Reach::NotFace;
                }
                let point = Point3::from(p.map(f64::from));
                match self.robot.plan_pick_in(scene, point, &front_pick) {
                    Ok(_) => Reach::Pickable,
                    Err(e) => Reach::Unreachable(e.to_string()),
                }
            })
            .collect();
        Ok(ReachMap {
            pixels,
            sealed,
            cups: scene.grip().cups(),
        })
    }
}
