//! The run's record: one `metrics.csv` row per evaluation, and `curves.png` (normalised
//! picks and out-of-workspace picks versus environment steps, as the paper's Fig. 4),
//! redrawn after every row.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;

use super::charts::{Chart, Series, save_line_charts};

/// One evaluation of the training run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LogRow {
    /// Environment steps taken by all actors so far.
    pub env_steps: u64,
    /// Learner updates so far.
    pub updates: u64,
    /// Actor episodes finished so far.
    pub episodes: u64,
    /// Seconds since the run (or its first start, when resumed) began.
    pub wall_s: f64,
    /// Greedy evaluation: mean successful picks / parcels in the scene.
    pub eval_picks: f32,
    /// Greedy evaluation: mean attempted picks outside W_I / parcels in the scene.
    pub eval_out_of_workspace: f32,
    /// Greedy evaluation: mean return.
    pub eval_return: f32,
    /// Mean loss of the updates since the previous row.
    pub loss: f32,
    /// Mean Q(s, a) of the updates since the previous row.
    pub mean_q: f32,
    /// Uniform random over in-workspace pixels on the same evaluation seeds.
    pub baseline_picks: f32,
}

const HEADER: &str = "env_steps,updates,episodes,wall_s,eval_picks,eval_out_of_workspace,eval_return,loss,mean_q,baseline_random_safe_picks";

/// Appends rows to `metrics.csv` and redraws `curves.png` in the run directory.
pub struct TrainingLog {
    csv: File,
    csv_path: PathBuf,
    png_path: PathBuf,
    rows: Vec<LogRow>,
}

impl TrainingLog {
    /// Opens `dir/metrics.csv`, keeping the rows already there (a resumed run continues
    /// its curve), or starts it with a header.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let csv_path = dir.join("metrics.csv");
        let rows = if csv_path.exists() {
            read_rows(&csv_path)?
        } else {
            Vec::new()
        };
        let mut csv = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&csv_path)
            .with_context(|| format!("cannot open {}", csv_path.display()))?;
        if rows.is_empty() && csv.metadata()?.len() == 0 {
            writeln!(csv, "{HEADER}")
                .with_context(|| format!("cannot write {}", csv_path.display()))?;
        }
        Ok(Self {
            csv,
            csv_path,
            png_path: dir.join("curves.png"),
            rows,
        })
    }

    /// The rows so far, oldest first.
    pub fn rows(&self) -> &[LogRow] {
        &self.rows
    }

    /// Writes a row (flushed to disk) and redraws the curves.
    pub fn push(&mut self, row: LogRow) -> anyhow::Result<()> {
        let r = row;
        writeln!(
            self.csv,
            "{},{},{},{:.1},{:.4},{:.4},{:.3},{:.5},{:.4},{:.4}",
            r.env_steps,
            r.updates,
            r.episodes,
            r.wall_s,
            r.eval_picks,
            r.eval_out_of_workspace,
            r.eval_return,
            r.loss,
            r.mean_q,
            r.baseline_picks
        )
        .and_then(|()| self.csv.sync_data())
        .with_context(|| format!("cannot write {} (disk full?)", self.csv_path.display()))?;
        self.rows.push(row);
        self.draw()
    }

    fn draw(&self) -> anyhow::Result<()> {
        let curve = |label: &str, color, value: fn(&LogRow) -> f32| Series {
            label: label.into(),
            points: self
                .rows
                .iter()
                .map(|r| (r.env_steps as f64, f64::from(value(r))))
                .collect(),
            band: Vec::new(),
            color,
        };
        let charts = [
            Chart {
                title: "successful picks / parcels".into(),
                x_label: "env steps".into(),
                y_range: Some((0.0, 1.0)),
                series: vec![
                    curve("greedy (mask)", [200, 40, 40], |r| r.eval_picks),
                    curve("random in W_I", [120, 120, 120], |r| r.baseline_picks),
                ],
            },
            Chart {
                title: "picks outside W_I / parcels".into(),
                x_label: "env steps".into(),
                y_range: Some((0.0, 1.0)),
                series: vec![curve("greedy (mask)", [40, 40, 200], |r| {
                    r.eval_out_of_workspace
                })],
            },
        ];
        save_line_charts(&self.png_path, &charts, (480, 320))
    }
}

/// The rows of a `metrics.csv`; a malformed line is an error naming it.
pub fn read_rows(path: &Path) -> anyhow::Result<Vec<LogRow>> {
    let file = File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut rows = Vec::new();
    for (index, line) in BufReader::new(file).lines().enumerate() {
        let line = line?;
        if index == 0 || line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        let bad = || {
            format!(
                "{} line {}: expected {} comma-separated numbers",
                path.display(),
                index + 1,
                HEADER.split(',').count()
            )
        };
        anyhow::ensure!(f.len() == 10, bad());
        let num = |i: usize| f[i].parse::<f64>().with_context(bad);
        rows.push(LogRow {
            env_steps: num(0)? as u64,
            updates: num(1)? as u64,
            episodes: num(2)? as u64,
            wall_s: num(3)?,
            eval_picks: num(4)? as f32,
            eval_out_of_workspace: num(5)? as f32,
            eval_return: num(6)? as f32,
            loss: num(7)? as f32,
            mean_q: num(8)? as f32,
            baseline_picks: num(9)? as f32,
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_survive_reopening_and_the_png_is_written() {
        let dir = std::env::temp_dir().join(format!("unload-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut log = TrainingLog::open(&dir).unwrap();
        let row = LogRow {
            env_steps: 42,
            updates: 40,
            eval_picks: 0.5,
            ..LogRow::default()
        };
        log.push(row).unwrap();
        drop(log);
        let mut log = TrainingLog::open(&dir).unwrap();
        assert_eq!(log.rows().len(), 1);
        assert_eq!(log.rows()[0].env_steps, 42);
        log.push(LogRow {
            env_steps: 84,
            ..row
        })
        .unwrap();
        assert!(image::open(dir.join("curves.png")).is_ok());
        assert_eq!(
            std::fs::read_to_string(dir.join("metrics.csv"))
                .unwrap()
                .lines()
                .count(),
            3
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_corrupt_csv_is_an_error_naming_the_line() {
        let dir = std::env::temp_dir().join(format!("unload-log-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("metrics.csv"), format!("{HEADER}\n1,2,oops\n")).unwrap();
        let error = TrainingLog::open(&dir)
            .err()
            .expect("corrupt file must be refused")
            .to_string();
        assert!(error.contains("line 2"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
