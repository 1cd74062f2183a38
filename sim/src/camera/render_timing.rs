//! Render times for the benchmark report (measured, never asserted).

use std::time::Instant;

use super::renderer::Camera;
use super::scene_box::SceneBox;

/// Median wall time of the two renders of one scene, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderTiming {
    /// [`Camera::render_observation`].
    pub observation_ms: f64,
    /// [`Camera::render_full`].
    pub full_ms: f64,
}

impl Camera {
    /// Renders `boxes` `repeats` times (at least once) at each size on this thread and
    /// reports the median times.
    pub fn time_renders(&self, boxes: &[SceneBox], repeats: usize) -> RenderTiming {
        RenderTiming {
            observation_ms: median_ms(repeats, || {
                std::hint::black_box(self.render_observation(boxes));
            }),
            full_ms: median_ms(repeats, || {
                std::hint::black_box(self.render_full(boxes));
            }),
        }
    }
}

fn median_ms(repeats: usize, mut run: impl FnMut()) -> f64 {
    let mut times: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let start = Instant::now();
            run();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    crate::bench::median(&mut times)
}
