//! A pick drawn for people: the scene before the pick, seen by the full camera, with the
//! pad where it pressed on the parcel: the outline of its plate, the cups that sealed
//! filled green, the others red; cut to the part around the pad.

use crate::camera::{Camera, Frame};
use crate::config::PadConfig;
use crate::planner::Contact;
use nalgebra::Point3;
use rapier3d::math::Vector;

/// Points along each drawn circle and rectangle side.
const OUTLINE_POINTS: usize = 32;
/// Fill colours: a sealed cup, a cup that did not seal.
const SEALED: [u8; 3] = [40, 200, 60];
const OPEN: [u8; 3] = [220, 40, 40];
/// The plate's outline.
const PLATE: [u8; 3] = [250, 250, 250];
/// How much of a fill colour covers the picture under it.
const FILL_ALPHA: f32 = 0.75;

/// Width and height of a pick picture: the part of the full frame around the pad (px).
const PICTURE: [usize; 2] = [480, 360];

/// `full` (a full frame of `camera` before the pick) with `contact`'s pad drawn on it (the
/// tool's cups `pad`), cut to the [`PICTURE`] around the pad's centre.
pub fn pick_picture(mut full: Frame, camera: &Camera, pad: &PadConfig, contact: &Contact) -> Frame {
    draw_contact(&mut full, camera, pad, contact);
    let centre = contact.tool * Vector::ZERO;
    let (u, v) = camera
        .project_full(Point3::new(centre.x, centre.y, centre.z))
        .unwrap_or((full.width as f32 / 2.0, full.height as f32 / 2.0));
    crop(&full, u, v)
}

/// The [`PICTURE`] of `frame` centred as near (u, v) as the frame allows (the whole frame
/// where it is smaller).
fn crop(frame: &Frame, u: f32, v: f32) -> Frame {
    let [w, h] = [PICTURE[0].min(frame.width), PICTURE[1].min(frame.height)];
    let start =
        |c: f32, size: usize, n: usize| ((c - size as f32 / 2.0).max(0.0) as usize).min(n - size);
    let (u0, v0) = (start(u, w, frame.width), start(v, h, frame.height));
    let window = Window {
        width: frame.width,
        u0,
        v0,
        w,
        h,
    };
    Frame {
        width: w,
        height: h,
        rgb: window.cut(&frame.rgb, 3),
        depth: window.cut(&frame.depth, 1),
        xyz: window.cut(&frame.xyz, 1),
        segmentation: window.cut(&frame.segmentation, 1),
    }
}

/// A w x h window at column u0, row v0 of an image `width` wide.
struct Window {
    width: usize,
    u0: usize,
    v0: usize,
    w: usize,
    h: usize,
}

impl Window {
    /// The window's part of a row-major per-pixel array of `per_pixel` values each.
    fn cut<T: Copy>(&self, values: &[T], per_pixel: usize) -> Vec<T> {
        (self.v0..self.v0 + self.h)
            .flat_map(|row| {
                let i = per_pixel * (row * self.width + self.u0);
                values[i..i + per_pixel * self.w].iter().copied()
            })
            .collect()
    }
}

/// Draws `contact`'s pad (the tool's cups `pad`) onto `frame`, a full frame of `camera`.
fn draw_contact(frame: &mut Frame, camera: &Camera, pad: &PadConfig, contact: &Contact) {
    let project = |y: f32, z: f32| {
        let p = contact.tool * Vector::new(0.0, y, z);
        camera.project_full(Point3::new(p.x, p.y, p.z))
    };
    let [w, h] = pad.size.map(|s| s / 2.0);
    let corners = [(-w, -h), (w, -h), (w, h), (-w, h)];
    let plate: Option<Vec<(f32, f32)>> = (0..4 * OUTLINE_POINTS)
        .map(|i| {
            let (side, k) = (i / OUTLINE_POINTS, i % OUTLINE_POINTS);
            let (a, b) = (corners[side], corners[(side + 1) % 4]);
            let t = k as f32 / OUTLINE_POINTS as f32;
            project(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)
        })
        .collect();
    if let Some(plate) = plate {
        outline(frame, &plate, PLATE);
    }
    for &[y, z] in &pad.cups {
        let rim: Option<Vec<(f32, f32)>> = (0..OUTLINE_POINTS)
            .map(|k| {
                let a = std::f32::consts::TAU * k as f32 / OUTLINE_POINTS as f32;
                project(y + pad.cup_radius * a.cos(), z + pad.cup_radius * a.sin())
            })
            .collect();
        let Some(rim) = rim else { continue };
        let sealed = contact.sealed.contains(&[y, z]);
        fill(frame, &rim, if sealed { SEALED } else { OPEN });
        outline(frame, &rim, [20, 20, 20]);
    }
}

/// Blends `color` over the pixels inside the convex polygon `points`.
fn fill(frame: &mut Frame, points: &[(f32, f32)], color: [u8; 3]) {
    let (lo, hi) = bounds(frame, points);
    for v in lo.1..hi.1 {
        for u in lo.0..hi.0 {
            let c = (u as f32 + 0.5, v as f32 + 0.5);
            if inside_convex(points, c) {
                blend(frame, u, v, color, FILL_ALPHA);
            }
        }
    }
}

/// Draws the closed polyline `points`, 2 pixels wide.
fn outline(frame: &mut Frame, points: &[(f32, f32)], color: [u8; 3]) {
    for (i, a) in points.iter().enumerate() {
        let b = points[(i + 1) % points.len()];
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for s in 0..=steps {
            let t = s as f32 / steps as f32;
            let (u, v) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                let (pu, pv) = ((u + du - 0.5).floor(), (v + dv - 0.5).floor());
                if pu >= 0.0 && pv >= 0.0 {
                    blend(frame, pu as usize, pv as usize, color, 1.0);
                }
            }
        }
    }
}

/// The pixel box around `points`, clipped to the frame: (min u, min v), (max u, max v).
fn bounds(frame: &Frame, points: &[(f32, f32)]) -> ((usize, usize), (usize, usize)) {
    let clip = |x: f32, n: usize| (x.max(0.0) as usize).min(n);
    let (mut lo, mut hi) = ((f32::MAX, f32::MAX), (f32::MIN, f32::MIN));
    for &(u, v) in points {
        lo = (lo.0.min(u), lo.1.min(v));
        hi = (hi.0.max(u), hi.1.max(v));
    }
    (
        (
            clip(lo.0.floor(), frame.width),
            clip(lo.1.floor(), frame.height),
        ),
        (
            clip(hi.0.ceil(), frame.width),
            clip(hi.1.ceil(), frame.height),
        ),
    )
}

/// Whether `c` lies inside the convex polygon `points` (either winding).
fn inside_convex(points: &[(f32, f32)], c: (f32, f32)) -> bool {
    let side = |i: usize| {
        let (a, b) = (points[i], points[(i + 1) % points.len()]);
        (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0)
    };
    let sides: Vec<f32> = (0..points.len()).map(side).collect();
    sides.iter().all(|&s| s >= 0.0) || sides.iter().all(|&s| s <= 0.0)
}

/// Mixes `color` into pixel (u, v) by `alpha` (ignored outside the frame).
fn blend(frame: &mut Frame, u: usize, v: usize, color: [u8; 3], alpha: f32) {
    if u >= frame.width || v >= frame.height {
        return;
    }
    let i = 3 * (v * frame.width + u);
    for (k, &c) in color.iter().enumerate() {
        let old = f32::from(frame.rgb[i + k]);
        frame.rgb[i + k] = (old + (f32::from(c) - old) * alpha).round() as u8;
    }
}
