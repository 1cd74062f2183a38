//! The camera's numbers, loaded from `assets/camera.toml` and validated.

use std::path::Path;

use anyhow::{Context, Result, bail, ensure};
use serde::Deserialize;

/// The embedded default, `assets/camera.toml`.
const DEFAULT_TOML: &str = include_str!("../../../assets/camera.toml");

/// Largest supersampling factor accepted (colour samples per pixel along each axis).
const MAX_SUPERSAMPLE: usize = 15;

/// Camera intrinsics, pose, observation crop, clip range and shading.
///
/// Only validated configs exist: build one with [`CameraConfig::default`] (the embedded
/// `assets/camera.toml`), [`CameraConfig::from_toml_str`] or [`CameraConfig::from_path`]
/// (it deliberately has no `Deserialize`, which would skip the checks).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    pub(super) values: CameraValues,
}

/// The sections of `assets/camera.toml`, as parsed.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct CameraValues {
    pub(super) full: FullImage,
    pub(super) pose: Pose,
    pub(super) observation: Observation,
    pub(super) clip: Clip,
    pub(super) shading: Shading,
}

/// The full picture and the pinhole model shared by every image of the camera.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct FullImage {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) fx: f32,
    pub(super) fy: f32,
    pub(super) cx: f32,
    pub(super) cy: f32,
    pub(super) supersample: usize,
}

impl FullImage {
    /// The pinhole model of the full picture.
    pub(super) fn pinhole(&self) -> super::pinhole::Pinhole {
        super::pinhole::Pinhole {
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
        }
    }
}

/// Camera position and orientation in the world frame.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Pose {
    pub(super) position: [f32; 3],
    pub(super) roll_pitch_yaw: [f32; 3],
}

/// The observation: a crop of the full frame resized to `width x height`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Observation {
    /// Full-frame rows `[start, end)`.
    pub(super) crop_rows: [usize; 2],
    /// Full-frame columns `[start, end)`.
    pub(super) crop_cols: [usize; 2],
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) supersample: usize,
}

/// Depth clip range along the optical axis, metres.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Clip {
    pub(super) near: f32,
    pub(super) far: f32,
}

/// One directional light plus ambient, and the colours of what is not a parcel.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Shading {
    pub(super) light_direction: [f32; 3],
    pub(super) ambient: f32,
    pub(super) diffuse: f32,
    pub(super) floor_color: [f32; 3],
    pub(super) background_color: [f32; 3],
}

impl Default for CameraConfig {
    /// The embedded `assets/camera.toml` (a test checks that it is valid).
    fn default() -> Self {
        Self::from_toml_str(DEFAULT_TOML).expect("the embedded assets/camera.toml is valid")
    }
}

impl CameraConfig {
    /// The far end of the depth clip range (m): no pixel sees farther along the optical axis.
    pub fn far(&self) -> f32 {
        self.values.clip.far
    }

    /// A bound on every world coordinate of a point the camera sees (m): the camera's
    /// distance from the origin plus twice the far clip (every ray lies within 60 degrees
    /// of the optical axis, so it is at most twice as long as its depth).
    pub fn point_bound(&self) -> f32 {
        let [x, y, z] = self.values.pose.position;
        (x * x + y * y + z * z).sqrt() + 2.0 * self.far()
    }

    /// Parses and validates a camera config in the format of `assets/camera.toml`.
    pub fn from_toml_str(text: &str) -> Result<Self> {
        let values: CameraValues = toml::from_str(text).map_err(|e| {
            anyhow::anyhow!(
                "camera config is not valid TOML of the assets/camera.toml format: {}",
                unload_types::config_text::bounded(&e.to_string())
            )
        })?;
        values.validate()?;
        Ok(Self { values })
    }

    /// Reads, parses and validates a camera config file.
    pub fn from_path(path: &Path) -> Result<Self> {
        let text = unload_types::config_text::read_config_text(path, "camera config")?;
        Self::from_toml_str(&text).with_context(|| format!("in camera config {}", path.display()))
    }
}

impl CameraValues {
    fn validate(&self) -> Result<()> {
        let full = &self.full;
        ensure!(
            full.width > 0 && full.height > 0,
            "camera config: full.width and full.height must be positive (got {} x {})",
            full.width,
            full.height
        );
        for (name, f) in [("full.fx", full.fx), ("full.fy", full.fy)] {
            ensure!(
                f.is_finite() && f > 0.0,
                "camera config: {name} = {f} must be a positive focal length in pixels"
            );
        }
        ensure!(
            (0.0..=full.width as f32).contains(&full.cx)
                && (0.0..=full.height as f32).contains(&full.cy),
            "camera config: principal point (full.cx, full.cy) = ({}, {}) must lie inside the \
             {} x {} frame",
            full.cx,
            full.cy,
            full.width,
            full.height
        );
        check_supersample("full.supersample", full.supersample)?;

        let pose = &self.pose;
        ensure!(
            pose.position
                .iter()
                .chain(&pose.roll_pitch_yaw)
                .all(|x| x.is_finite()),
            "camera config: pose.position and pose.roll_pitch_yaw must be finite numbers"
        );

        let obs = &self.observation;
        check_crop("rows", obs.crop_rows, "full.height", full.height)?;
        check_crop("cols", obs.crop_cols, "full.width", full.width)?;
        ensure!(
            obs.width > 0 && obs.height > 0,
            "camera config: observation.width and observation.height must be positive (got {} \
             x {})",
            obs.width,
            obs.height
        );
        check_supersample("observation.supersample", obs.supersample)?;

        let clip = &self.clip;
        ensure!(
            clip.near.is_finite()
                && clip.far.is_finite()
                && 0.0 < clip.near
                && clip.near < clip.far,
            "camera config: clip range [near, far] = [{}, {}] must satisfy 0 < near < far",
            clip.near,
            clip.far
        );

        let shading = &self.shading;
        let light = shading.light_direction;
        ensure!(
            light.iter().all(|x| x.is_finite()) && light.iter().any(|&x| x != 0.0),
            "camera config: shading.light_direction = {light:?} must be a finite non-zero vector"
        );
        for (name, k) in [("ambient", shading.ambient), ("diffuse", shading.diffuse)] {
            ensure!(
                (0.0..=1.0).contains(&k),
                "camera config: shading.{name} = {k} must lie in [0, 1]"
            );
        }
        for (name, color) in [
            ("floor_color", shading.floor_color),
            ("background_color", shading.background_color),
        ] {
            ensure!(
                color.iter().all(|c| (0.0..=1.0).contains(c)),
                "camera config: shading.{name} = {color:?} must have components in [0, 1]"
            );
        }
        Ok(())
    }
}

/// A crop `[start, end)` must be non-empty and inside `0..=size`.
fn check_crop(axis: &str, [start, end]: [usize; 2], size_name: &str, size: usize) -> Result<()> {
    if start >= end || end > size {
        bail!(
            "camera config: observation.crop_{axis} = [{start}, {end}) must be a non-empty \
             range inside the frame ({size_name} = {size})"
        );
    }
    Ok(())
}

/// Odd so that the centre sample of a pixel is its pixel-centre ray.
fn check_supersample(name: &str, n: usize) -> Result<()> {
    ensure!(
        n % 2 == 1 && n <= MAX_SUPERSAMPLE,
        "camera config: {name} = {n} must be odd (1, 3, 5, ...) and at most {MAX_SUPERSAMPLE}: \
         the centre sample of each pixel gives its depth, xyz and segmentation"
    );
    Ok(())
}
