//! The ablation's results for people: `ablation.csv` (one row per run),
//! `ablation-curves.png` (picks and outside-W_I picks vs env steps: the mean across
//! seeds with a min-max band, one colour per variant, like the paper's Fig. 4) and
//! `ablation-box.png` (final fresh-seed picks per variant).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use super::{RunResult, VARIANTS, Variant};
use unload_report::charts::{BoxGroup, Chart, Series, save_box_plot, save_line_charts};
use unload_report::training_log::{LogRow, read_rows};

const HEADER: &str = "mask,reward,seed,env_steps,picks,outside_wi,wall_s";
/// Points of the curves' common env-step grid.
const GRID: usize = 24;

/// Writes the CSV and both pictures for `results` into `out`.
pub fn write_report(out: &Path, results: &[RunResult]) -> anyhow::Result<()> {
    let mut csv = format!("{HEADER}\n");
    for r in results {
        let reward = serde_json::to_value(r.reward)?;
        writeln!(
            csv,
            "{},{},{},{},{:.4},{:.4},{:.1}",
            r.mask,
            reward.as_str().unwrap_or_default(),
            r.seed,
            r.env_steps,
            r.picks,
            r.outside_wi,
            r.wall_s
        )?;
    }
    let path = out.join("ablation.csv");
    std::fs::write(&path, csv).with_context(|| format!("cannot write {}", path.display()))?;

    let boxes: Vec<BoxGroup> = VARIANTS
        .iter()
        .map(|&v| BoxGroup {
            label: v.label(),
            values: of(results, v).map(|r| f64::from(r.picks)).collect(),
            color: color(v),
        })
        .collect();
    save_box_plot(
        &out.join("ablation-box.png"),
        "final picks / parcels on held-out seeds",
        "picks / parcels",
        (0.0, 1.0),
        &boxes,
        (640, 400),
    )?;

    let mut curves = Vec::new();
    for &variant in &VARIANTS {
        let logs = of(results, variant)
            .map(|r| {
                let dir = out
                    .join("runs")
                    .join(format!("{}-seed{}", variant.name(), r.seed));
                read_rows(&dir.join("metrics.csv"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        curves.push((variant, logs));
    }
    let panel = |title: &str, value: fn(&LogRow) -> f32| Chart {
        title: title.into(),
        x_label: "env steps".into(),
        y_range: Some((0.0, 1.0)),
        series: curves
            .iter()
            .filter(|(_, logs)| !logs.is_empty())
            .map(|(variant, logs)| band_series(*variant, logs, value))
            .collect(),
    };
    save_line_charts(
        &out.join("ablation-curves.png"),
        &[
            panel("picks / parcels (training evaluations)", |r| r.eval_picks),
            panel("picks outside W_I / parcels", |r| r.eval_out_of_workspace),
        ],
        (560, 380),
    )
}

fn of(results: &[RunResult], variant: Variant) -> impl Iterator<Item = &RunResult> {
    results.iter().filter(move |r| r.variant() == variant)
}

/// Mean and min-max across seeds of `value`, each seed's curve read at the same env
/// steps (its last evaluation at or before each grid point; a run that ended keeps its
/// final value), from the first point every seed has evaluated.
fn band_series(variant: Variant, logs: &[Vec<LogRow>], value: fn(&LogRow) -> f32) -> Series {
    let end = logs
        .iter()
        .filter_map(|rows| rows.last().map(|r| r.env_steps))
        .max()
        .unwrap_or(0);
    let mut points = Vec::new();
    let mut band = Vec::new();
    for i in 0..=GRID {
        let x = end * i as u64 / GRID as u64;
        let at: Vec<f64> = logs
            .iter()
            .filter_map(|rows| rows.iter().rev().find(|r| r.env_steps <= x))
            .map(|r| f64::from(value(r)))
            .collect();
        if at.len() < logs.len() || at.is_empty() {
            continue; // before some seed's first evaluation
        }
        let mean = at.iter().sum::<f64>() / at.len() as f64;
        let (lo, hi) = at
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        points.push((x as f64, mean));
        band.push((x as f64, lo, hi));
    }
    Series {
        label: format!("{} ({} seeds)", variant.label(), logs.len()),
        points,
        band,
        color: color(variant),
    }
}

fn color(variant: Variant) -> [u8; 3] {
    match (variant.mask, variant.reward) {
        (false, unload_sim::RewardKind::Binary) => [120, 120, 120],
        (false, unload_sim::RewardKind::Vertical) => [230, 140, 30],
        (true, unload_sim::RewardKind::Binary) => [40, 90, 210],
        (true, unload_sim::RewardKind::Vertical) => [200, 40, 40],
        (_, unload_sim::RewardKind::ParcelCentre) => [40, 160, 90],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(env_steps: u64, picks: f32) -> LogRow {
        LogRow {
            env_steps,
            eval_picks: picks,
            ..LogRow::default()
        }
    }

    #[test]
    fn the_band_spans_the_seeds_and_the_line_is_their_mean() {
        let logs = vec![
            vec![row(10, 0.2), row(50, 0.4), row(100, 0.6)],
            vec![row(20, 0.4), row(60, 0.8), row(120, 1.0)],
        ];
        let series = band_series(VARIANTS[3], &logs, |r| r.eval_picks);
        // Up to the longer run (120 steps), from the first point both seeds have (20).
        let last = series.points.last().unwrap(); // seed 0 holds 0.6, seed 1 has 1.0
        assert!(last.0 == 120.0 && (last.1 - 0.8).abs() < 1e-6, "{last:?}");
        assert!(series.points.iter().all(|p| p.0 >= 20.0));
        let at = |x: f64| {
            let i = series.points.iter().position(|p| p.0 == x).unwrap();
            (series.points[i].1, series.band[i].1, series.band[i].2)
        };
        let (mean, lo, hi) = at(100.0); // seed 0 at 100: 0.6; seed 1 at 60: 0.8
        assert!((mean - 0.7).abs() < 1e-6 && (lo - 0.6).abs() < 1e-6 && (hi - 0.8).abs() < 1e-6);
        assert_eq!(series.band.len(), series.points.len());
    }
}
