//! The RGB-D camera: a CPU ray caster over the floor plane and oriented boxes.
//!
//! One pinhole model (see `pinhole`) serves projection, the rendered rays and the
//! point map alike. The 64 x 64 observation is rendered directly with the intrinsics
//! equivalent to cropping and resizing the full 720 x 1280 frame; its colour is
//! supersampled, while depth, xyz and segmentation come from each pixel-centre ray, so
//! every xyz is a real surface point.

mod camera_config;
mod footprint;
mod frame;
mod look;
mod pinhole;
mod ray_box;
mod renderer;
mod scene_box;
#[cfg(test)]
mod tests;

pub use camera_config::CameraConfig;
pub use frame::Frame;
pub use look::{Look, Patch};
pub use renderer::Camera;
pub use scene_box::SceneBox;
