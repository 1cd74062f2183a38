//! The CPU ray caster: floor plane and oriented boxes, Lambert shading, supersampled
//! colour, pixel-centre depth, point map and segmentation.

use nalgebra::{Matrix3, Point3, Vector3};

use super::camera_config::CameraConfig;
use super::footprint::Footprint;
use super::frame::Frame;
use super::pinhole::{CameraPose, Pinhole};
use super::ray_box::{RayBox, face_normal};
use super::scene_box::SceneBox;

/// Sample code of a ray that hits nothing; the floor is 1, box `i` face `f` is `2 + 6i + f`.
const NOTHING: u32 = 0;
const FLOOR: u32 = 1;
const FIRST_BOX: u32 = 2;

/// The RGB-D camera of the task: renders the 64 x 64 observation and the full frame.
#[derive(Debug, Clone)]
pub struct Camera {
    pose: CameraPose,
    full: Pinhole,
    full_supersample: usize,
    observation: Pinhole,
    /// The observation's sample rays, made once.
    observation_rays: RayGrid,
    near: f32,
    far: f32,
    /// Unit vector towards the light.
    light: Vector3<f32>,
    ambient: f32,
    diffuse: f32,
    floor_color: [f32; 3],
    background_color: [f32; 3],
}

/// The sample rays of one image: `supersample x supersample` per pixel, row-major over
/// the sample grid, each scaled to unit depth.
#[derive(Debug, Clone)]
struct RayGrid {
    /// The image's intrinsics scaled by the supersampling: sample `k` has centre `k + 0.5`.
    samples: Pinhole,
    supersample: usize,
    /// World direction of each sample ray, unit optical-axis component.
    dirs: Vec<Vector3<f32>>,
    /// Depth at which each sample ray meets the floor, `INFINITY` outside the clip range.
    floor_depth: Vec<f32>,
}

impl RayGrid {
    fn new(image: &Pinhole, supersample: usize, pose: &CameraPose, near: f32, far: f32) -> Self {
        // The whole image "resized" to the sample grid.
        let samples = image.crop_resized(
            [0, image.height],
            [0, image.width],
            image.width * supersample,
            image.height * supersample,
        );
        let dirs: Vec<_> = (0..samples.height)
            .flat_map(|row| (0..samples.width).map(move |col| (col, row)))
            .map(|(col, row)| pose.rotation * samples.ray(col as f32 + 0.5, row as f32 + 0.5))
            .collect();
        let floor_depth = dirs
            .iter()
            .map(|d| {
                let t = -pose.position.z / d.z;
                if (near..=far).contains(&t) {
                    t
                } else {
                    f32::INFINITY
                }
            })
            .collect();
        Self {
            samples,
            supersample,
            dirs,
            floor_depth,
        }
    }
}

impl Camera {
    /// A camera with the config's pose, intrinsics, clip range and shading; prepares the
    /// observation's sample rays.
    pub fn new(config: &CameraConfig) -> Self {
        let config = &config.values;
        let full = config.full.pinhole();
        let obs = &config.observation;
        let observation = full.crop_resized(obs.crop_rows, obs.crop_cols, obs.width, obs.height);
        let pose = CameraPose::new(config.pose.position, config.pose.roll_pitch_yaw);
        let (near, far) = (config.clip.near, config.clip.far);
        let shading = &config.shading;
        Self {
            pose,
            full,
            full_supersample: config.full.supersample,
            observation,
            observation_rays: RayGrid::new(&observation, obs.supersample, &pose, near, far),
            near,
            far,
            light: Vector3::from(shading.light_direction).normalize(),
            ambient: shading.ambient,
            diffuse: shading.diffuse,
            floor_color: shading.floor_color,
            background_color: shading.background_color,
        }
    }

    /// The observation image (64 x 64 by default): the config's crop of the full frame,
    /// rendered directly with the crop-equivalent intrinsics, colour supersampled.
    pub fn render_observation(&self, boxes: &[SceneBox]) -> Frame {
        self.render(&self.observation_rays, boxes)
    }

    /// The full picture (720 x 1280 by default) with the same pinhole model; makes its
    /// rays on each call (tens of milliseconds).
    pub fn render_full(&self, boxes: &[SceneBox]) -> Frame {
        let grid = RayGrid::new(
            &self.full,
            self.full_supersample,
            &self.pose,
            self.near,
            self.far,
        );
        self.render(&grid, boxes)
    }

    /// Where the camera stands in the world.
    pub fn position(&self) -> Point3<f32> {
        self.pose.position
    }

    /// Continuous image coordinates `(u = column, v = row)` of a world point in the
    /// observation; pixel `(u.floor(), v.floor())` contains it if inside the image.
    /// `None` if the point is not in front of the camera.
    pub fn project_observation(&self, p: Point3<f32>) -> Option<(f32, f32)> {
        self.observation.project(self.pose.camera_point(p))
    }

    /// Continuous image coordinates `(u = column, v = row)` of a world point in the full
    /// frame; `None` if the point is not in front of the camera.
    pub fn project_full(&self, p: Point3<f32>) -> Option<(f32, f32)> {
        self.full.project(self.pose.camera_point(p))
    }

    fn render(&self, grid: &RayGrid, boxes: &[SceneBox]) -> Frame {
        // Nearest hit per sample: depth and sample code.
        let mut depth = grid.floor_depth.clone();
        let mut code: Vec<u32> = depth
            .iter()
            .map(|t| if t.is_finite() { FLOOR } else { NOTHING })
            .collect();
        let stride = grid.samples.width;
        for (i, b) in boxes.iter().enumerate() {
            let Some(footprint) = Footprint::new(b, &self.pose, &grid.samples, self.near, self.far)
            else {
                continue;
            };
            let ray_box = RayBox::new(b, &self.pose);
            let first_code = FIRST_BOX + 6 * i as u32;
            for row in footprint.rows() {
                let Some(cols) = footprint.cols(row) else {
                    continue;
                };
                let span = row * stride + cols.start()..=row * stride + cols.end();
                let samples = grid.dirs[span.clone()].iter();
                for ((dir, t), c) in samples.zip(&mut depth[span.clone()]).zip(&mut code[span]) {
                    // Within the clip range and nearer than what this sample already sees.
                    if let Some((t_hit, face)) = ray_box.hit(dir, self.near, t.min(self.far)) {
                        *t = t_hit;
                        *c = first_code + u32::from(face);
                    }
                }
            }
        }
        self.resolve(grid, boxes, &depth, &code)
    }

    /// Brightness of a surface with world normal `normal`.
    fn shade(&self, normal: Vector3<f32>) -> f32 {
        self.ambient + self.diffuse * normal.dot(&self.light).max(0.0)
    }

    /// Colour of every sample code for this scene: exact for the floor and plain boxes;
    /// boxes with markings are coloured per sample by [`Self::marked_color`].
    fn palette(&self, boxes: &[SceneBox]) -> Vec<[f32; 3]> {
        let floor = self.floor_color.map(|c| c * self.shade(Vector3::z()));
        let mut palette = vec![self.background_color, floor];
        for b in boxes {
            palette.extend((0..6).map(|face| {
                let k = self.shade(b.rotation * face_normal(face));
                b.look.color.map(|c| c * k)
            }));
        }
        palette
    }

    /// Colour of a sample that hit face `face` of box `b` at depth `t` along `dir`.
    fn marked_color(
        &self,
        b: &SceneBox,
        to_box: &Matrix3<f32>,
        face: u8,
        dir: &Vector3<f32>,
        t: f32,
    ) -> [f32; 3] {
        let hit = self.pose.position + dir * t;
        let local = Point3::from(to_box * (hit - b.center));
        let normal = face_normal(face);
        let k = self.shade(b.rotation * normal);
        b.look
            .color_at(&local, &normal, &b.half_extents)
            .map(|c| c * k)
    }

    /// Averages each pixel's sample colours; its centre sample gives depth, xyz, id.
    fn resolve(&self, grid: &RayGrid, boxes: &[SceneBox], depth: &[f32], code: &[u32]) -> Frame {
        let palette = self.palette(boxes);
        let to_box: Vec<Option<Matrix3<f32>>> = boxes
            .iter()
            .map(|b| {
                (!b.look.is_plain()).then(|| b.rotation.inverse().to_rotation_matrix().into_inner())
            })
            .collect();
        let color_of = |sample: usize| {
            let c = code[sample];
            if c >= FIRST_BOX {
                let (i, face) = (((c - FIRST_BOX) / 6) as usize, ((c - FIRST_BOX) % 6) as u8);
                if let Some(to_box) = &to_box[i] {
                    let (dir, t) = (&grid.dirs[sample], depth[sample]);
                    return self.marked_color(&boxes[i], to_box, face, dir, t);
                }
            }
            palette[c as usize]
        };
        let s = grid.supersample;
        let stride = grid.samples.width;
        let (width, height) = (stride / s, grid.samples.height / s);
        let n = width * height;
        let mut frame = Frame {
            width,
            height,
            rgb: Vec::with_capacity(3 * n),
            depth: Vec::with_capacity(n),
            xyz: Vec::with_capacity(n),
            segmentation: Vec::with_capacity(n),
        };
        let weight = 1.0 / (s * s) as f32;
        for row in 0..height {
            for col in 0..width {
                let first = row * s * stride + col * s;
                let mut sum = [0.0f32; 3];
                for sub_row in 0..s {
                    let start = first + sub_row * stride;
                    for sample in start..start + s {
                        let color = color_of(sample);
                        sum = [sum[0] + color[0], sum[1] + color[1], sum[2] + color[2]];
                    }
                }
                frame
                    .rgb
                    .extend(sum.map(|c| ((c * weight).clamp(0.0, 1.0) * 255.0 + 0.5) as u8));

                let centre = first + (s / 2) * stride + s / 2;
                let c = code[centre];
                let (t, segment) = match c {
                    NOTHING => (f32::INFINITY, Frame::NOTHING),
                    FLOOR => (depth[centre], Frame::FLOOR),
                    _ => {
                        let id = boxes[((c - FIRST_BOX) / 6) as usize].id;
                        (depth[centre], i32::try_from(id).unwrap_or(i32::MAX))
                    }
                };
                frame.depth.push(t);
                frame.xyz.push(if t.is_finite() {
                    (self.pose.position + grid.dirs[centre] * t).coords.into()
                } else {
                    [f32::NAN; 3]
                });
                frame.segmentation.push(segment);
            }
        }
        frame
    }
}
