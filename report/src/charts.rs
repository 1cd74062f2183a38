//! Charts as PNG with plotters: line charts with optional min-max bands (training and
//! ablation curves) and box plots (final picks per variant). Text uses DejaVu Sans from
//! the `dejavu` crate, so no system fonts are needed.

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use plotters::coord::Shift;
use plotters::prelude::*;

/// One line of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Points (x, y), drawn in order; non-finite points are skipped.
    pub points: Vec<(f64, f64)>,
    /// A shaded band (x, low, high) around the line, e.g. min-max across seeds; empty
    /// for none.
    pub band: Vec<(f64, f64, f64)>,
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

/// One box of a box plot: the values of a group (e.g. one variant's seeds).
#[derive(Clone, Debug)]
pub struct BoxGroup {
    /// Label under the box.
    pub label: String,
    /// The values; an empty group draws no box.
    pub values: Vec<f64>,
    /// Box colour.
    pub color: [u8; 3],
}

/// Line colours for series that are told apart by colour alone (seeds, roles).
pub const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [255, 127, 14],
    [148, 103, 189],
    [140, 86, 75],
];

const FONT: &str = "sans-serif";

/// Writes the line charts side by side, each `panel` = (width, height) pixels.
pub fn save_line_charts(path: &Path, charts: &[Chart], panel: (u32, u32)) -> anyhow::Result<()> {
    let size = (panel.0 * charts.len().max(1) as u32, panel.1);
    save_png(path, size, |root| {
        for (area, chart) in root
            .split_evenly((1, charts.len().max(1)))
            .iter()
            .zip(charts)
        {
            draw_line_chart(area, chart)?;
        }
        Ok(())
    })
}

/// Writes one box plot of `groups` with y range `y_range`.
pub fn save_box_plot(
    path: &Path,
    title: &str,
    y_label: &str,
    y_range: (f64, f64),
    groups: &[BoxGroup],
    size: (u32, u32),
) -> anyhow::Result<()> {
    save_png(path, size, |root| {
        let n = groups.len().max(1) as f64;
        let mut chart = ChartBuilder::on(root)
            .caption(title, (FONT, 18))
            .margin(12)
            .x_label_area_size(36)
            .y_label_area_size(52)
            .build_cartesian_2d(-0.5..n - 0.5, y_range.0..y_range.1)?;
        let label_of = |x: &f64| {
            let i = x.round();
            let label = groups.get(i as usize).map(|g| g.label.clone());
            label
                .filter(|_| (x - i).abs() < 1e-6 && i >= 0.0)
                .unwrap_or_default()
        };
        chart
            .configure_mesh()
            .y_desc(y_label)
            .x_labels(groups.len().max(1))
            .x_label_formatter(&label_of)
            .disable_x_mesh()
            .light_line_style(RGBColor(245, 245, 245))
            .label_style((FONT, 13))
            .draw()?;
        for (i, group) in groups.iter().enumerate() {
            let Some([min, q1, median, q3, max]) = five_numbers(&group.values) else {
                continue;
            };
            let (x, w) = (i as f64, 0.18);
            let stroke = rgb(group.color).stroke_width(2);
            let line = |points: [(f64, f64); 2]| PathElement::new(points, stroke);
            chart.draw_series([Rectangle::new([(x - w, q1), (x + w, q3)], stroke)])?;
            chart.draw_series([
                line([(x - w, median), (x + w, median)]),
                line([(x, q3), (x, max)]),
                line([(x, q1), (x, min)]),
                line([(x - w / 2.0, max), (x + w / 2.0, max)]),
                line([(x - w / 2.0, min), (x + w / 2.0, min)]),
            ])?;
            chart.draw_series(
                (group.values.iter()).map(|&v| Circle::new((x, v), 3, rgb(group.color).filled())),
            )?;
        }
        Ok(())
    })
}

/// Min, first quartile, median, third quartile and max (linear interpolation between
/// order statistics); `None` for no finite value. Whiskers end at the data, not at
/// 1.5 IQR fences: with a few seeds every point matters.
fn five_numbers(values: &[f64]) -> Option<[f64; 5]> {
    let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let at = |q: f64| {
        let pos = q * (v.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (pos - lo as f64)
    };
    Some([v[0], at(0.25), at(0.5), at(0.75), v[v.len() - 1]])
}

fn draw_line_chart(area: &DrawingArea<BitMapBackend, Shift>, chart: &Chart) -> anyhow::Result<()> {
    let finite = |&(x, y): &(f64, f64)| x.is_finite() && y.is_finite();
    let points = || {
        chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied().filter(finite))
    };
    let x = padded_range(points().map(|p| p.0));
    let y = chart.y_range.unwrap_or_else(|| {
        let bands = chart
            .series
            .iter()
            .flat_map(|s| s.band.iter().flat_map(|b| [b.1, b.2]));
        padded_range(points().map(|p| p.1).chain(bands))
    });
    let mut plot = ChartBuilder::on(area)
        .caption(&chart.title, (FONT, 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(48)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    plot.configure_mesh()
        .x_desc(&chart.x_label)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_labels(6)
        .y_labels(6)
        .light_line_style(RGBColor(245, 245, 245))
        .label_style((FONT, 13))
        .draw()?;
    for series in &chart.series {
        let color = rgb(series.color);
        if !series.band.is_empty() {
            let upper = series.band.iter().map(|&(x, _, high)| (x, high));
            let lower = series.band.iter().rev().map(|&(x, low, _)| (x, low));
            let outline: Vec<(f64, f64)> = upper.chain(lower).filter(finite).collect();
            plot.draw_series(std::iter::once(Polygon::new(
                outline,
                color.mix(0.18).filled(),
            )))?;
        }
        plot.draw_series(LineSeries::new(
            series.points.iter().copied().filter(finite),
            color.stroke_width(2),
        ))?
        .label(series.label.as_str())
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    if !chart.series.is_empty() {
        plot.configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font((FONT, 13))
            .draw()?;
    }
    Ok(())
}

/// Draws into an RGB buffer with `draw` and writes it as PNG.
fn save_png(
    path: &Path,
    (width, height): (u32, u32),
    draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    register_font();
    let mut buffer = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (width, height)).into_drawing_area();
        root.fill(&WHITE)?;
        draw(&root)?;
        root.present()?;
    }
    let image = image::RgbImage::from_raw(width, height, buffer)
        .context("chart buffer does not match its size")?;
    image
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded DejaVu Sans always parses; a failure would only lose the text.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

fn rgb([r, g, b]: [u8; 3]) -> RGBColor {
    RGBColor(r, g, b)
}

/// The range of `values` padded by 5% (a flat or empty range gets +-1).
fn padded_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(path: &Path, color: [u8; 3]) -> usize {
        let image = image::open(path).unwrap().to_rgb8();
        image.pixels().filter(|p| p.0 == color).count()
    }

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("unload-charts-{}-{name}.png", std::process::id()))
    }

    #[test]
    fn lines_and_bands_are_drawn_in_their_colour() {
        let red = [200, 40, 40];
        let chart = Chart {
            title: "picks".into(),
            x_label: "env steps".into(),
            y_range: Some((0.0, 1.0)),
            series: vec![Series {
                label: "greedy".into(),
                points: vec![(0.0, 0.1), (50.0, 0.5), (100.0, 0.9), (150.0, f64::NAN)],
                band: vec![(0.0, 0.0, 0.2), (100.0, 0.7, 1.0)],
                color: red,
            }],
        };
        let path = temp("line");
        save_line_charts(&path, &[chart.clone(), chart], (400, 300)).unwrap();
        let image = image::open(&path).unwrap().to_rgb8();
        assert_eq!(image.dimensions(), (800, 300));
        assert!(count(&path, red) > 200, "the line is drawn");
        // The band is the line colour mixed with white: light red pixels.
        let light = image
            .pixels()
            .filter(|p| p.0[0] > 220 && p.0[1] < 215 && p.0[1] > 180);
        assert!(light.count() > 1000, "the band is shaded");
        // The title is rendered: dark glyph pixels in the caption rows above the plot.
        let caption = image
            .enumerate_pixels()
            .filter(|(_, y, p)| *y < 24 && p.0[0] < 100);
        assert!(caption.count() > 30, "the title text is drawn");
        std::fs::remove_file(path).unwrap();
    }

    #[test]
    fn box_plots_draw_each_group_and_empty_data_is_fine() {
        let blue = [40, 40, 200];
        let groups = [
            BoxGroup {
                label: "mask + R_v".into(),
                values: vec![0.6, 0.7, 0.8],
                color: blue,
            },
            BoxGroup {
                label: "none".into(),
                values: vec![],
                color: [0, 160, 0],
            },
        ];
        let path = temp("box");
        save_box_plot(
            &path,
            "final picks",
            "picks / parcels",
            (0.0, 1.0),
            &groups,
            (500, 300),
        )
        .unwrap();
        assert!(count(&path, blue) > 100, "the box is drawn");
        assert_eq!(count(&path, [0, 160, 0]), 0, "an empty group draws nothing");
        assert_eq!(five_numbers(&[0.8, 0.6]), Some([0.6, 0.65, 0.7, 0.75, 0.8]));
        assert_eq!(five_numbers(&[f64::NAN]), None);
        save_line_charts(&path, &[Chart::default()], (300, 200)).unwrap();
        std::fs::remove_file(path).unwrap();
    }
}
