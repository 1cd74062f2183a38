//! The generalization table as CSV and JSON, and a box plot of the per-episode pick rates
//! (learned checkpoints of one training family pooled into one box).

use std::fmt::Write;
use std::path::Path;

use anyhow::Context;

use super::Cell;
use unload_report::charts::{BoxGroup, save_box_plot};

const HEADER: &str = "policy,train_scene,eval_scene,checkpoint,episodes,picks,picks_min,picks_max,iqm,iqm_low,iqm_high,outside_wi,fallen,cases_per_hour,failures";

/// Writes `generalization.{csv,json,png}` into `out`.
pub fn write_report(out: &Path, cells: &[Cell]) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut csv = format!("{HEADER}\n");
    for c in cells {
        let extreme = |f: fn(f32, f32) -> f32, start| c.pick_rates.iter().copied().fold(start, f);
        let failures: Vec<String> = c.failures.iter().map(|(k, n)| format!("{k}={n}")).collect();
        let checkpoint = c.checkpoint.as_ref().map(|p| p.display().to_string());
        writeln!(
            csv,
            "{},{},{},{},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.2},{:.0},{}",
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
    )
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
