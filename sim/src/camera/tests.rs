use std::f32::consts::FRAC_PI_4;

use nalgebra::{Point3, Rotation3, UnitQuaternion, Vector3};

use super::pinhole::CameraPose;
use super::{Camera, CameraConfig, Frame, Look, Patch, SceneBox};

const HALF: f32 = 0.125;

/// The paper's 7 x 6 wall with offset 5 mm; neighbouring parcels get different shades.
fn wall() -> Vec<SceneBox> {
    let d = 0.005;
    (0..7)
        .flat_map(|k| (0..6).map(move |j| (k, j)))
        .map(|(k, j)| {
            let shade = 0.5 + ((k * 6 + j) * 7 % 11) as f32 / 10.0;
            SceneBox {
                center: Point3::new(
                    1.895 + d,
                    0.58 - 0.25 * j as f32 - d,
                    0.12 + 0.25 * k as f32 + d,
                ),
                rotation: UnitQuaternion::identity(),
                half_extents: Vector3::repeat(HALF),
                look: Look::plain([156.0, 117.0, 95.0].map(|c| (shade * c / 255.0).min(1.0))),
                id: (k * 6 + j) as u32,
            }
        })
        .collect()
}

fn camera() -> Camera {
    Camera::new(&CameraConfig::default())
}

fn pixel(frame: &Frame, col: usize, row: usize) -> [u8; 3] {
    let i = 3 * (row * frame.width + col);
    frame.rgb[i..i + 3].try_into().unwrap()
}

#[test]
fn rotation_is_rz_ry_rx() {
    let pose = CameraPose::new([0.0; 3], [1.155, 3.156, -5.154]);
    let explicit = Rotation3::from_axis_angle(&Vector3::z_axis(), -5.154)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), 3.156)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), 1.155);
    assert!((pose.rotation.matrix() - explicit.matrix()).abs().max() < 1e-5);
}

#[test]
fn stack_centre_projects_near_the_reference_pixel() {
    let (u, v) = camera()
        .project_full(Point3::new(1.77, -0.05, 0.9))
        .unwrap();
    assert!(
        (u - 631.0).abs() < 3.0 && (v - 336.0).abs() < 3.0,
        "({u}, {v})"
    );
}

#[test]
fn optical_axis_projects_to_principal_point_and_behind_is_none() {
    let cam = camera();
    let pose = CameraPose::new([-0.205, 0.859, 1.764], [1.155, 3.156, -5.154]);
    let axis = pose.rotation * Vector3::z();
    let (u, v) = cam.project_full(pose.position + 2.0 * axis).unwrap();
    assert!(
        (u - 640.0).abs() < 1e-2 && (v - 360.0).abs() < 1e-2,
        "({u}, {v})"
    );
    assert_eq!(cam.project_full(pose.position - 2.0 * axis), None);
    assert_eq!(cam.project_observation(pose.position - 2.0 * axis), None);
}

#[test]
fn observation_projection_is_the_crop_of_the_full_projection() {
    let cam = camera();
    for p in [
        Point3::new(1.77, -0.05, 0.9),
        Point3::new(1.77, 0.7, 1.7),
        Point3::new(1.77, -0.67, 0.0),
        Point3::new(1.0, 0.3, 0.0),
    ] {
        let (u, v) = cam.project_full(p).unwrap();
        let (uo, vo) = cam.project_observation(p).unwrap();
        let (ue, ve) = ((u - 350.0) * 64.0 / 495.0, (v - 75.0) * 64.0 / 524.0);
        assert!(
            (uo - ue).abs() < 1e-3 && (vo - ve).abs() < 1e-3,
            "{p}: {uo},{vo} vs {ue},{ve}"
        );
    }
}

#[test]
fn box_pixels_lie_on_their_box_and_inner_ones_on_the_front_face() {
    let boxes = wall();
    let frame = camera().render_observation(&boxes);
    let (w, h) = (frame.width, frame.height);
    let mut front = 0;
    for row in 0..h {
        for col in 0..w {
            let id = frame.segmentation[row * w + col];
            let Ok(index) = usize::try_from(id) else {
                continue;
            };
            let b = &boxes[index];
            let local = b.rotation.inverse() * (Point3::from(frame.xyz[row * w + col]) - b.center);
            let outside = (local.abs() - b.half_extents).max();
            assert!(
                outside.abs() < 1e-3,
                "pixel ({col}, {row}) is {outside} m off box {id}"
            );
            // Away from the image border and from other ids: the parcel's front face.
            let inner = (1..h - 1).contains(&row)
                && (1..w - 1).contains(&col)
                && (row - 1..=row + 1)
                    .all(|r| (col - 1..=col + 1).all(|c| frame.segmentation[r * w + c] == id));
            if inner {
                let x = frame.xyz[row * w + col][0];
                let face_x = b.center.x - HALF;
                assert!(
                    (x - face_x).abs() < 0.01,
                    "pixel ({col}, {row}) x = {x}, face {face_x}"
                );
                front += 1;
            }
        }
    }
    assert!(front > 1000, "only {front} inner parcel pixels");
}

#[test]
fn xyz_reprojects_to_the_pixel_centre_at_its_depth() {
    let cam = camera();
    let frame = cam.render_observation(&wall());
    let pose = CameraPose::new([-0.205, 0.859, 1.764], [1.155, 3.156, -5.154]);
    for (i, (xyz, depth)) in frame.xyz.iter().zip(&frame.depth).enumerate() {
        if !depth.is_finite() {
            assert!(xyz.iter().all(|c| c.is_nan()));
            continue;
        }
        let (col, row) = (
            (i % frame.width) as f32 + 0.5,
            (i / frame.width) as f32 + 0.5,
        );
        let (u, v) = cam.project_observation(Point3::from(*xyz)).unwrap();
        assert!((u - col).abs() < 1e-2 && (v - row).abs() < 1e-2);
        let z = pose.camera_point(Point3::from(*xyz)).z;
        assert!((z - depth).abs() < 1e-4 && (0.6..=6.0).contains(depth));
    }
}

#[test]
fn floor_pixels_are_on_the_floor_outside_the_workspace() {
    let frame = camera().render_observation(&wall());
    let floor: Vec<_> = (0..frame.segmentation.len())
        .filter(|&i| frame.segmentation[i] == Frame::FLOOR)
        .collect();
    assert!(floor.len() > 50, "only {} floor pixels", floor.len());
    for i in floor {
        let z = frame.xyz[i][2];
        assert!(z.abs() < 1e-3 && z < 0.14, "floor pixel {i} at z = {z}");
    }
}

#[test]
fn render_is_deterministic() {
    let cam = camera();
    let boxes = wall();
    let bits = |f: &Frame| -> Vec<u32> {
        f.depth
            .iter()
            .chain(f.xyz.iter().flatten())
            .map(|x| x.to_bits())
            .collect()
    };
    let (a, b) = (
        cam.render_observation(&boxes),
        cam.render_observation(&boxes),
    );
    assert_eq!(a.rgb, b.rgb);
    assert_eq!(a.segmentation, b.segmentation);
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn neighbouring_parcels_and_the_floor_differ_in_colour() {
    let cam = camera();
    let boxes = wall();
    let frame = cam.render_observation(&boxes);
    // Colour at the middle of each parcel's front face.
    let face_pixel = |b: &SceneBox| {
        let (u, v) = cam
            .project_observation(b.center - Vector3::x() * HALF)
            .unwrap();
        let (col, row) = (u as usize, v as usize);
        assert_eq!(frame.segmentation[row * frame.width + col], b.id as i32);
        pixel(&frame, col, row)
    };
    let floor = (0..frame.segmentation.len())
        .find(|&i| frame.segmentation[i] == Frame::FLOOR)
        .unwrap();
    let floor_rgb = pixel(&frame, floor % frame.width, floor / frame.width);
    for (i, b) in boxes.iter().enumerate() {
        let rgb = face_pixel(b);
        assert_ne!(rgb, floor_rgb);
        if i % 6 < 5 {
            assert_ne!(rgb, face_pixel(&boxes[i + 1]), "parcels {i} and {}", i + 1);
        }
        if i + 6 < boxes.len() {
            assert_ne!(rgb, face_pixel(&boxes[i + 6]), "parcels {i} and {}", i + 6);
        }
    }
}

#[test]
fn faces_of_one_box_are_shaded_differently() {
    let turned = SceneBox {
        center: Point3::new(1.5, 0.0, 0.3),
        rotation: UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_4),
        half_extents: Vector3::repeat(0.3),
        look: Look::plain([0.6, 0.45, 0.37]),
        id: 7,
    };
    let frame = camera().render_full(&[turned]);
    let mut colours: Vec<[u8; 3]> = (0..frame.segmentation.len())
        .filter(|&i| frame.segmentation[i] == 7)
        .map(|i| pixel(&frame, i % frame.width, i / frame.width))
        .collect();
    colours.sort();
    colours.dedup();
    assert!(colours.len() >= 3, "faces gave only {colours:?}");
}

#[test]
fn full_frame_agrees_with_the_observation() {
    let cam = camera();
    let boxes = wall();
    let (obs, full) = (cam.render_observation(&boxes), cam.render_full(&boxes));
    assert_eq!((full.width, full.height), (1280, 720));
    assert_eq!((obs.width, obs.height), (64, 64));
    let agree = (0..64 * 64)
        .filter(|&i| {
            let col = ((i % 64) as f32 + 0.5) * 495.0 / 64.0 + 350.0;
            let row = ((i / 64) as f32 + 0.5) * 524.0 / 64.0 + 75.0;
            full.segmentation[row as usize * 1280 + col as usize] == obs.segmentation[i]
        })
        .count();
    assert!(
        agree > 64 * 64 * 95 / 100,
        "only {agree} of 4096 pixels agree"
    );
}

#[test]
fn boxes_at_or_around_the_camera_do_not_break_the_render() {
    let cam = camera();
    let around = |half: f32, id| SceneBox {
        center: Point3::new(-0.205, 0.859, 1.764),
        rotation: UnitQuaternion::identity(),
        half_extents: Vector3::repeat(half),
        look: Look::plain([1.0; 3]),
        id,
    };
    let frame = cam.render_observation(&[around(0.1, 1), around(10.0, 2)]);
    assert_eq!(frame.rgb.len(), 64 * 64 * 3);
    // The small box is nearer than the clip range; the camera is inside the big one.
    assert!(frame.segmentation.iter().all(|&s| s < 0));
}

#[test]
fn default_config_is_the_embedded_asset() {
    let text = include_str!("../../../assets/camera.toml");
    assert_eq!(
        CameraConfig::from_toml_str(text).unwrap(),
        CameraConfig::default()
    );
}

#[test]
fn config_rejects_bad_values_with_clear_errors() {
    let text = include_str!("../../../assets/camera.toml");
    for (from, to, expected) in [
        ("fx = 639.2", "fx = -639.2", "full.fx"),
        (
            "crop_cols = [350, 845]",
            "crop_cols = [350, 1300]",
            "crop_cols",
        ),
        (
            "crop_rows = [75, 599]",
            "crop_rows = [599, 75]",
            "crop_rows",
        ),
        ("supersample = 3", "supersample = 4", "must be odd"),
        ("far = 6.0", "far = 0.5", "0 < near < far"),
        ("ambient = 0.3", "ambient = -1.0", "shading.ambient"),
        ("width = 64", "widht = 64", "unknown field"),
    ] {
        assert!(text.contains(from), "{from}");
        let err = CameraConfig::from_toml_str(&text.replacen(from, to, 1)).unwrap_err();
        let message = format!("{err:#}");
        assert!(message.contains(expected), "{to}: {message}");
    }
    let missing = std::path::Path::new("/nonexistent/camera.toml");
    let message = format!("{:#}", CameraConfig::from_path(missing).unwrap_err());
    assert!(message.contains("/nonexistent/camera.toml"), "{message}");
}

/// Convex hull (counter-clockwise in image coordinates) of `points`.
fn hull(mut points: Vec<(f32, f32)>) -> Vec<(f32, f32)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let cross = |o: (f32, f32), a: (f32, f32), b: (f32, f32)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut chain: Vec<(f32, f32)> = Vec::new();
    for pass in [points.clone(), points.into_iter().rev().collect()] {
        let start = chain.len();
        for p in pass {
            while chain.len() >= start + 2
                && cross(chain[chain.len() - 2], chain[chain.len() - 1], p) <= 0.0
            {
                chain.pop();
            }
            chain.push(p);
        }
        chain.pop();
    }
    chain
}

/// Signed distance (pixels, positive inside) of `p` to the convex polygon `hull`, exact
/// inside and a lower bound on the distance outside.
fn inside_by(hull: &[(f32, f32)], p: (f32, f32)) -> f32 {
    (0..hull.len())
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
            let (ex, ey) = (b.0 - a.0, b.1 - a.1);
            (ex * (p.1 - a.1) - ey * (p.0 - a.0)) / (ex * ex + ey * ey).sqrt()
        })
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn a_turned_and_tilted_carton_covers_the_projection_of_its_corners() {
    let cam = camera();
    for (axis, angle) in [
        ([0.0, 0.0, 1.0], 0.3),
        ([1.0, 2.0, 3.0], 0.7),
        ([-2.0, 1.0, 0.5], 1.2),
    ] {
        let rotation = UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::from(axis)),
            angle,
        );
        let carton = SceneBox {
            center: Point3::new(1.9, 0.1, 0.8),
            rotation,
            half_extents: Vector3::new(0.2, 0.3, 0.15),
            look: Look::plain([0.8, 0.6, 0.4]),
            id: 3,
        };
        let frame = cam.render_full(&[carton]);
        let corners: Vec<(f32, f32)> = (0..8)
            .map(|i| {
                let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
                let h = carton.half_extents;
                let local = Vector3::new(sign(1) * h.x, sign(2) * h.y, sign(4) * h.z);
                cam.project_full(carton.center + rotation * local).unwrap()
            })
            .collect();
        let outline = hull(corners);
        let (mut inside, mut wrong) = (0, Vec::new());
        for (i, &seen) in frame.segmentation.iter().enumerate() {
            let centre = (
                (i % frame.width) as f32 + 0.5,
                (i / frame.width) as f32 + 0.5,
            );
            let d = inside_by(&outline, centre);
            if d > 1.0 {
                inside += 1;
            }
            if (d > 1.0 && seen != 3) || (d < -1.0 && seen == 3) {
                wrong.push((centre, d, seen));
            }
        }
        assert!(
            inside > 1000,
            "axis {axis:?}: the carton covers only {inside} pixels"
        );
        assert!(
            wrong.is_empty(),
            "axis {axis:?}: {} pixels disagree, first {:?}",
            wrong.len(),
            wrong.first()
        );
    }
}

#[test]
fn tape_and_labels_are_drawn_where_they_are_on_the_carton() {
    let cam = camera();
    let tan = [0.55, 0.4, 0.25];
    let label = Patch {
        color: [1.0, 1.0, 1.0],
        center: [0.1, -0.05],
        half: [0.06, 0.04],
    };
    let carton = SceneBox {
        center: Point3::new(1.9, 0.0, 0.5),
        rotation: UnitQuaternion::identity(),
        half_extents: Vector3::new(0.2, 0.25, 0.2),
        look: Look {
            color: [0.2, 0.2, 0.2],
            tape: Some(tan),
            patches: [Some(label), None],
        },
        id: 1,
    };
    let frame = cam.render_full(&[carton]);
    let colour_at = |world: [f32; 3]| {
        let (u, v) = cam.project_full(Point3::from(world)).unwrap();
        pixel(&frame, u as usize, v as usize)
    };
    let front = 1.9 - 0.2;
    let plain = colour_at([front, -0.15, 0.4]);
    let on_label = colour_at([front, 0.1, 0.45]);
    // The tape's flap down the front face (its top edge is at z = 0.7).
    let on_tape = colour_at([front, 0.0, 0.67]);
    assert!(
        on_label.iter().zip(&plain).all(|(l, p)| *l > p + 40),
        "label {on_label:?} vs {plain:?}"
    );
    assert!(
        on_tape[0] > plain[0] + 20 && on_tape != on_label,
        "tape {on_tape:?} vs {plain:?}"
    );
    // Outside the markings the face is its plain colour: the same as a plain carton's.
    let bare = cam.render_full(&[SceneBox {
        look: Look::plain([0.2, 0.2, 0.2]),
        ..carton
    }]);
    let (u, v) = cam.project_full(Point3::new(front, -0.15, 0.4)).unwrap();
    assert_eq!(plain, pixel(&bare, u as usize, v as usize));
}
