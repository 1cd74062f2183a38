//! What the soak saw, every sample period: each role's memory, descriptors and threads,
//! and the IPC files; written as CSV and PNG, and judged against the soak's bars.

use super::processes::ProcessSample;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use unload_launcher::supervisor::RoleKind;
use unload_report::charts::{Chart, PALETTE, Series, save_line_charts};

/// One sample: every process of the faulted run, and the IPC file counts.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Seconds since the soak started.
    pub t_s: f64,
    /// The run's processes.
    pub processes: Vec<ProcessSample>,
    /// Files in /dev/shm.
    pub shm_files: usize,
    /// Files under /tmp/iceoryx2.
    pub iceoryx2_files: usize,
}

/// Writes the samples as CSV: one row per process and sample.
pub fn write_csv(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let mut text = String::from("t_s,role,pid,rss_mib,fds,threads,shm_files,iceoryx2_files\n");
    for s in samples {
        for p in &s.processes {
            writeln!(
                text,
                "{:.1},{},{},{:.2},{},{},{},{}",
                s.t_s,
                p.role.name(),
                p.pid,
                p.rss_mib,
                p.fds,
                p.threads,
                s.shm_files,
                s.iceoryx2_files
            )?;
        }
    }
    std::fs::write(path, text)?;
    Ok(())
}

/// Writes memory, descriptors, threads per role and the IPC files over time as PNG.
pub fn write_png(path: &Path, samples: &[Sample]) -> anyhow::Result<()> {
    let minutes = |s: &Sample| s.t_s / 60.0;
    let per_role = |title: &str, value: fn(&ProcessSample) -> f64| {
        let mut lines: BTreeMap<RoleKind, Vec<(f64, f64)>> = BTreeMap::new();
        for s in samples {
            for p in &s.processes {
                lines
                    .entry(p.role)
                    .or_default()
                    .push((minutes(s), value(p)));
            }
        }
        Chart {
            title: title.into(),
            x_label: "minutes".into(),
            y_range: None,
            series: lines
                .into_iter()
                .enumerate()
                .map(|(i, (role, points))| Series {
                    label: role.name(),
                    points,
                    band: Vec::new(),
                    color: PALETTE[i % PALETTE.len()],
                })
                .collect(),
        }
    };
    let files = Chart {
        title: "IPC files".into(),
        x_label: "minutes".into(),
        y_range: None,
        series: vec![
            Series {
                label: "/dev/shm".into(),
                points: samples
                    .iter()
                    .map(|s| (minutes(s), s.shm_files as f64))
                    .collect(),
                band: Vec::new(),
                color: PALETTE[0],
            },
            Series {
                label: "/tmp/iceoryx2".into(),
                points: samples
                    .iter()
                    .map(|s| (minutes(s), s.iceoryx2_files as f64))
                    .collect(),
                band: Vec::new(),
                color: PALETTE[1],
            },
        ],
    };
    let charts = [
        per_role("resident memory (MiB)", |p| p.rss_mib),
        per_role("open file descriptors", |p| p.fds as f64),
        per_role("threads", |p| p.threads as f64),
        files,
    ];
    save_line_charts(path, &charts, (520, 380))
}

/// The growth of one role's memory and descriptors after the warm-up.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Growth {
    /// The role.
    pub role: String,
    /// Median RSS over the first window after the warm-up, then over the last (MiB).
    pub rss_mib: (f64, f64),
    /// The same of the open descriptors.
    pub fds: (f64, f64),
    /// max(last / first) - 1 of the two.
    pub growth: f64,
}

/// Each role's growth from the window after `warmup_s` to the last window of the same
/// length (`window_s`); roles seen in both windows only.
pub fn growth(samples: &[Sample], warmup_s: f64, window_s: f64) -> Vec<Growth> {
    let end = samples.last().map_or(0.0, |s| s.t_s);
    let in_window = |from: f64, role: RoleKind, value: fn(&ProcessSample) -> f64| {
        let mut values: Vec<f64> = samples
            .iter()
            .filter(|s| s.t_s >= from && s.t_s < from + window_s)
            .flat_map(|s| s.processes.iter().filter(|p| p.role == role).map(value))
            .collect();
        unload_sim::bench::median(&mut values)
    };
    let mut roles: Vec<RoleKind> = samples
        .iter()
        .flat_map(|s| s.processes.iter().map(|p| p.role))
        .collect();
    roles.sort();
    roles.dedup();
    let last = end - window_s;
    roles
        .into_iter()
        .filter_map(|role| {
            let rss = (
                in_window(warmup_s, role, |p| p.rss_mib),
                in_window(last, role, |p| p.rss_mib),
            );
            let fds = (
                in_window(warmup_s, role, |p| p.fds as f64),
                in_window(last, role, |p| p.fds as f64),
            );
            let ratio = |(a, b): (f64, f64)| b / a - 1.0;
            let growth = ratio(rss).max(ratio(fds));
            growth.is_finite().then(|| Growth {
                role: role.name(),
                rss_mib: rss,
                fds,
                growth,
            })
        })
        .collect()
}
