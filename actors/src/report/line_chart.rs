//! Line charts rendered straight into an RGB image (training curves as PNG), with
//! axes, tick labels and a legend in an 8x8 bitmap font. No system fonts needed.

use font8x8::{BASIC_FONTS, UnicodeFonts};
use image::{Rgb, RgbImage};

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x, y), drawn in order; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: [u8; 3],
}

/// One panel: a title, axis labels, an optional fixed y range and its lines.
#[derive(Clone, Debug, Default)]
pub struct Chart {
    /// Text above the plot area.
    pub title: String,
    /// Text under the x axis.
    pub x_label: String,
    /// Fixed y range; `None` fits the data.
    pub y_range: Option<(f64, f64)>,
    /// The lines.
    pub series: Vec<Series>,
}

const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
const INK: Rgb<u8> = Rgb([30, 30, 30]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
const MARGIN_LEFT: i64 = 64;
const MARGIN_RIGHT: i64 = 16;
const MARGIN_TOP: i64 = 28;
const MARGIN_BOTTOM: i64 = 44;
const TICKS: usize = 5;

/// Renders the charts side by side, each `panel_width` x `panel_height` pixels.
pub fn render(charts: &[Chart], panel_width: u32, panel_height: u32) -> RgbImage {
    let width = panel_width * charts.len().max(1) as u32;
    let mut image = RgbImage::from_pixel(width, panel_height, BACKGROUND);
    for (i, chart) in charts.iter().enumerate() {
        let left = i as i64 * panel_width as i64;
        draw_panel(
            &mut image,
            chart,
            left,
            panel_width as i64,
            panel_height as i64,
        );
    }
    image
}

fn draw_panel(image: &mut RgbImage, chart: &Chart, left: i64, width: i64, height: i64) {
    let points = || {
        chart
            .series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|(x, y)| x.is_finite() && y.is_finite())
    };
    let (x_min, x_max) = padded_range(points().map(|p| p.0));
    let (y_min, y_max) = chart
        .y_range
        .unwrap_or_else(|| padded_range(points().map(|p| p.1)));
    let plot = PlotArea {
        x0: left + MARGIN_LEFT,
        x1: left + width - MARGIN_RIGHT,
        y0: MARGIN_TOP,
        y1: height - MARGIN_BOTTOM,
        x_min,
        x_max,
        y_min,
        y_max,
    };

    for tick in 0..TICKS {
        let f = tick as f64 / (TICKS - 1) as f64;
        let (x_value, y_value) = (x_min + f * (x_max - x_min), y_min + f * (y_max - y_min));
        let (gx, gy) = (plot.px(x_value), plot.py(y_value));
        draw_line(image, (gx, plot.y0), (gx, plot.y1), GRID, 1);
        draw_line(image, (plot.x0, gy), (plot.x1, gy), GRID, 1);
        let x_text = format_tick(x_value);
        draw_text(
            image,
            &x_text,
            gx - 4 * x_text.len() as i64,
            plot.y1 + 6,
            INK,
        );
        let y_text = format_tick(y_value);
        draw_text(
            image,
            &y_text,
            plot.x0 - 6 - 8 * y_text.len() as i64,
            gy - 4,
            INK,
        );
    }
    draw_line(image, (plot.x0, plot.y1), (plot.x1, plot.y1), INK, 1);
    draw_line(image, (plot.x0, plot.y0), (plot.x0, plot.y1), INK, 1);
    draw_text(image, &chart.title, plot.x0, 8, INK);
    let x_label_x = (plot.x0 + plot.x1) / 2 - 4 * chart.x_label.len() as i64;
    draw_text(image, &chart.x_label, x_label_x, height - 16, INK);

    for (i, series) in chart.series.iter().enumerate() {
        let color = Rgb(series.color);
        let mut previous = None;
        for &(x, y) in series
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
        {
            let point = (plot.px(x), plot.py(y));
            if let Some(from) = previous {
                draw_line(image, from, point, color, 2);
            }
            previous = Some(point);
        }
        let legend_y = plot.y0 + 6 + 12 * i as i64;
        draw_line(
            image,
            (plot.x0 + 8, legend_y + 3),
            (plot.x0 + 24, legend_y + 3),
            color,
            2,
        );
        draw_text(image, &series.label, plot.x0 + 30, legend_y, INK);
    }
}

struct PlotArea {
    x0: i64,
    x1: i64,
    y0: i64,
    y1: i64,
    x_min: f64,
    x_max: f64,
    y_min: f64,
    y_max: f64,
}

impl PlotArea {
    fn px(&self, x: f64) -> i64 {
        self.x0
            + ((x - self.x_min) / (self.x_max - self.x_min) * (self.x1 - self.x0) as f64).round()
                as i64
    }

    fn py(&self, y: f64) -> i64 {
        self.y1
            - ((y - self.y_min) / (self.y_max - self.y_min) * (self.y1 - self.y0) as f64).round()
                as i64
    }
}

/// The data's range, widened so that a single value still spans an axis.
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        (0.0, 1.0)
    } else if hi - lo < 1e-9 {
        (lo - 0.5, hi + 0.5)
    } else {
        (lo, hi)
    }
}

fn format_tick(value: f64) -> String {
    let magnitude = value.abs();
    if magnitude >= 10_000.0 {
        format!("{:.0}k", value / 1000.0)
    } else if magnitude >= 10.0 || value == 0.0 {
        format!("{value:.0}")
    } else {
        format!("{value:.2}")
    }
}

fn put(image: &mut RgbImage, x: i64, y: i64, color: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < image.width() && (y as u32) < image.height() {
        image.put_pixel(x as u32, y as u32, color);
    }
}

/// Bresenham line, `thickness` pixels wide.
fn draw_line(
    image: &mut RgbImage,
    from: (i64, i64),
    to: (i64, i64),
    color: Rgb<u8>,
    thickness: i64,
) {
    let (mut x, mut y) = from;
    let (dx, dy) = ((to.0 - x).abs(), -(to.1 - y).abs());
    let (sx, sy) = ((to.0 - x).signum(), (to.1 - y).signum());
    let mut error = dx + dy;
    loop {
        for t in 0..thickness {
            put(image, x + t, y, color);
            put(image, x, y + t, color);
        }
        if (x, y) == to {
            break;
        }
        let doubled = 2 * error;
        if doubled >= dy {
            error += dy;
            x += sx;
        }
        if doubled <= dx {
            error += dx;
            y += sy;
        }
    }
}

fn draw_text(image: &mut RgbImage, text: &str, x: i64, y: i64, color: Rgb<u8>) {
    for (i, c) in text.chars().enumerate() {
        let Some(glyph) = BASIC_FONTS.get(c) else {
            continue;
        };
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits >> col & 1 == 1 {
                    put(image, x + 8 * i as i64 + col, y + row as i64, color);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_series_in_their_colour_inside_the_panel() {
        let chart = Chart {
            title: "picks".into(),
            x_label: "env steps".into(),
            y_range: Some((0.0, 1.0)),
            series: vec![Series {
                label: "greedy".into(),
                points: vec![(0.0, 0.0), (10.0, 1.0)],
                color: [200, 0, 0],
            }],
        };
        let image = render(&[chart.clone(), chart], 320, 240);
        assert_eq!((image.width(), image.height()), (640, 240));
        let red = image.pixels().filter(|p| p.0 == [200, 0, 0]).count();
        assert!(
            red > 300,
            "expected the diagonal line and legend in red, got {red} px"
        );
        // The right panel is drawn too.
        let right_red = (320..640)
            .flat_map(|x| (0..240).map(move |y| (x, y)))
            .filter(|&(x, y)| image.get_pixel(x, y).0 == [200, 0, 0])
            .count();
        assert!(right_red > 150);
    }

    #[test]
    fn empty_and_flat_data_do_not_panic() {
        let flat = Chart {
            series: vec![Series {
                label: "q".into(),
                points: vec![(1.0, 2.0), (1.0, 2.0), (f64::NAN, 1.0)],
                color: [0, 0, 200],
            }],
            ..Chart::default()
        };
        let image = render(&[Chart::default(), flat], 200, 150);
        assert_eq!(image.width(), 400);
    }
}
