//! The generalization table as CSV and JSON, a box plot of the per-episode pick rates
//! (learned checkpoints of one training family pooled into one box), and the training
//! curves of the checkpoints' runs, one panel per training family.

use std::fmt::Write;
use std::path::Path;

use anyhow::Context;

use super::{Cell, TrainingEvals};
use unload_report::charts::{BoxGroup, Chart, PALETTE, Series, save_box_plot, save_line_charts};

const HEADER: &str = "policy,train_scene,eval_scene,checkpoint,episodes,picks,picks_min,picks_max,iqm,iqm_low,iqm_high,outside_wi,fallen,cases_per_hour,training_last_eval,training_best_eval,failures";

/// Writes `generalization.{csv,json,png}` into `out`, and `generalization-curves.png`
/// when a checkpoint's run left its evaluations.
pub fn write_report(out: &Path, cells: &[Cell]) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut csv = format!("{HEADER}\n");
    for c in cells {
        let extreme = |f: fn(f32, f32) -> f32, start| c.pick_rates.iter().copied().fold(start, f);
        let failures: Vec<String> = c.failures.iter().map(|(k, n)| format!("{k}={n}")).collect();
        let checkpoint = c.checkpoint.as_ref().map(|p| p.display().to_string());
        let training = |f: fn(&TrainingEvals) -> f32| {
            c.training
                .as_ref()
                .map_or(String::new(), |t| format!("{:.4}", f(t)))
        };
        writeln!(
            csv,
            "{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2},{:.0},{},{},{}",
            quoted(&c.policy),
            c.train_scene.map_or("", |f| f.name()),
            c.eval_scene.name(),
            quoted(&checkpoint.unwrap_or_default()),
            c.pick_rates.len(),
            c.picks,
            extreme(f32::min, f32::INFINITY),
            extreme(f32::max, 0.0),
            c.iqm,
            c.iqm_ci[0],
            c.iqm_ci[1],
            c.outside_wi,
            c.fallen,
            c.cases_per_hour,
            training(|t| t.last),
            training(|t| t.best),
            quoted(&failures.join("; "))
        )?;
    }
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).with_context(|| format!("cannot write {}", path.display()))
    };
    write("generalization.csv", csv)?;
    write("generalization.json", serde_json::to_string_pretty(cells)?)?;

    let mut groups: Vec<BoxGroup> = Vec::new();
    // A pooled cell's episodes are in its seeds' box already.
    for c in cells.iter().filter(|c| c.seeds == 1) {
        let label = match c.train_scene {
            Some(train) => format!("{}: learned/{}", c.eval_scene.name(), train.name()),
            None => format!("{}: {}", c.eval_scene.name(), short(&c.policy)),
        };
        let values = c.pick_rates.iter().map(|&v| f64::from(v));
        match groups.iter_mut().find(|g| g.label == label) {
            Some(group) => group.values.extend(values),
            None => groups.push(BoxGroup {
                label,
                values: values.collect(),
                color: color(&c.policy),
            }),
        }
    }
    save_box_plot(
        &out.join("generalization.png"),
        "fraction of the scene picked, held-out seeds",
        "picks / parcels",
        (0.0, 1.0),
        &groups,
        ((150 * groups.len()).max(480) as u32, 420),
    )?;
    save_training_curves(&out.join("generalization-curves.png"), cells)
}

/// One panel per training family: each of its checkpoints' runs' evaluations against
/// env steps (the first evaluation family's cells only: the runs are the same on every
/// family). Nothing is written when no run left its evaluations.
fn save_training_curves(path: &Path, cells: &[Cell]) -> anyhow::Result<()> {
    let Some(first) = cells.first().map(|c| c.eval_scene) else {
        return Ok(());
    };
    let mut charts: Vec<Chart> = Vec::new();
    for c in cells.iter().filter(|c| c.eval_scene == first) {
        let (Some(train), Some(evals)) = (c.train_scene, &c.training) else {
            continue;
        };
        let title = format!("trained on {}: evaluations in training", train.name());
        let chart = match charts.iter_mut().find(|chart| chart.title == title) {
            Some(chart) => chart,
            None => {
                charts.push(Chart {
                    title,
                    x_label: "env steps".into(),
                    y_range: Some((0.0, 1.0)),
                    series: Vec::new(),
                });
                charts.last_mut().expect("just pushed")
            }
        };
        let run = c.checkpoint.as_ref().and_then(|p| p.parent());
        let label = run
            .and_then(|r| r.file_name())
            .map_or_else(|| "run".into(), |n| n.to_string_lossy().into_owned());
        chart.series.push(Series {
            label,
            points: evals
                .curve
                .iter()
                .map(|&(x, y)| (x as f64, f64::from(y)))
                .collect(),
            band: Vec::new(),
            color: PALETTE[chart.series.len() % PALETTE.len()],
        });
    }
    if charts.is_empty() {
        return Ok(());
    }
    save_line_charts(path, &charts, (560, 380))
}

/// A CSV text field: quoted, inner quotes doubled.
fn quoted(text: &str) -> String {
    format!("\"{}\"", text.replace('"', "\"\""))
}

fn short(policy: &str) -> &str {
    match policy {
        "scripted (privileged)" => "scripted*",
        "oracle (privileged search)" => "oracle*",
        "random in W_I" => "random",
        other => other,
    }
}

fn color(policy: &str) -> [u8; 3] {
    match policy {
        "scripted (privileged)" => [120, 120, 120],
        "oracle (privileged search)" => [40, 150, 70],
        "heuristic" => [230, 140, 20],
        "random in W_I" => [180, 40, 40],
        _ => [30, 90, 200],
    }
}
