//! The training phase: multi-process against single-process training, and the replay
//! ratio of a whole quick run.

use super::*;

/// One training run, measured over a window that starts at the first update.
pub(super) struct TrainRun {
    env_steps_per_s: f64,
    updates_per_s: f64,
    /// Sampled per inserted transition within the window.
    samples_per_insert: f64,
    window_s: f64,
    /// The run's own JSON summary (the last stdout line), if it printed one.
    summary: Option<Value>,
}

impl Bench {
    /// `unload train` with the quick preset: `--actors 1`, `--single-process`
    /// (1 actor thread), `--actors 2`, `--single-process --actors 2`. Returns the runs
    /// and the replay ratio error of the multi-process ones.
    pub(super) fn training(&self) -> anyhow::Result<(Value, Value)> {
        let quick = TrainConfig::preset("quick")?;
        let spi = quick.replay.rate_limiter.samples_per_insert;
        let mut runs = serde_json::Map::new();
        let mut ratios = serde_json::Map::new();
        for actors in [1u32, 2] {
            let multi = self.train(false, actors)?;
            let single = self.train(true, actors)?;
            ratios.insert(
                format!("actors_{actors}"),
                json!({
                    "env_steps_per_s": multi.env_steps_per_s / single.env_steps_per_s,
                    "updates_per_s": multi.updates_per_s / single.updates_per_s,
                }),
            );
            runs.insert(format!("multi_process_{actors}"), multi.to_json(spi));
            runs.insert(format!("single_process_{actors}"), single.to_json(spi));
        }
        runs.insert("multi_over_single".into(), Value::Object(ratios));
        // The rate limiter lets either side run `tolerance` sampled transitions ahead
        // (100 updates at the quick preset), which swamps a short window: the ratio is
        // measured over a whole run.
        let whole = self.whole_run()?;
        let achieved = whole["samples_per_insert"].as_f64();
        let error = achieved.map(|a| (a - spi).abs() / spi);
        let mut ratio = barred(error, "<= 0.05", |v| v <= RATIO_ERROR_BAR);
        ratio["achieved_samples_per_insert"] = json!(achieved);
        ratio["configured_samples_per_insert"] = json!(spi);
        ratio["run"] = whole;
        Ok((Value::Object(runs), ratio))
    }

    /// The quick preset's whole run with 2 actors (`unload train --actors 2 --preset
    /// quick`): its summary, whose `samples_per_insert` is the ratio achieved from the
    /// end of the random phase to the end.
    pub(super) fn whole_run(&self) -> anyhow::Result<Value> {
        progress("training: the quick preset's whole run, 2 actors (minutes)");
        let out = self.dir.0.join("train-whole");
        let out_arg = out.to_str().context("temp path is not UTF-8")?;
        let mut train = self.spawn(
            "train-whole",
            &[
                "train", "--preset", "quick", "--actors", "2", "--seed", "0", "--json", "--out",
                out_arg,
            ],
        )?;
        let deadline = Instant::now() + Duration::from_secs(3600);
        while train.child.try_wait()?.is_none() {
            anyhow::ensure!(!self.shutdown.requested(), "interrupted");
            anyhow::ensure!(
                Instant::now() < deadline,
                "the quick run did not finish within an hour"
            );
            std::thread::sleep(POLL);
        }
        let summary = train.stop(Duration::ZERO)?;
        let summary: Value = summary
            .as_deref()
            .and_then(|line| serde_json::from_str(line).ok())
            .context("the quick run printed no summary")?;
        Ok(json!({
            "env_steps": summary["env_steps"],
            "updates": summary["updates"],
            "wall_s": summary["wall_s"],
            "complete": summary["complete"],
            "samples_per_insert": summary["samples_per_insert"],
        }))
    }

    /// One `unload train` run: env steps (replay inserts) and updates per second over
    /// the window from its first update; then SIGTERM and its summary.
    pub(super) fn train(&self, single: bool, actors: u32) -> anyhow::Result<TrainRun> {
        let mode = if single {
            "single-process"
        } else {
            "multi-process"
        };
        progress(format_args!(
            "training: {mode}, {actors} actor(s), {} s window after the first update",
            self.window.as_secs_f64()
        ));
        let name = format!("train-{mode}-{actors}");
        let out = self.dir.0.join(&name);
        let out_arg = out.to_str().context("temp path is not UTF-8")?;
        let (actors_arg, steps) = (actors.to_string(), TRAIN_STEPS.to_string());
        let mut args = vec![
            "train",
            "--preset",
            "quick",
            "--actors",
            &actors_arg,
            "--steps",
            &steps,
            "--seed",
            "0",
            "--json",
            "--out",
            out_arg,
            "--metrics-addr",
            "127.0.0.1:0",
        ];
        if single {
            args.push("--single-process");
        }
        let mut train = self.spawn(&name, &args)?;
        // Multi-process, this is the launcher's own; the roles' are in its targets file.
        let own = train.metrics_addr(self)?;
        let (replay, learner) = if single {
            (own.clone(), own)
        } else {
            self.role_addresses(&out.join("prometheus-targets.json"), &mut train)?
        };
        self.wait_for(
            "first update",
            Duration::from_secs(300),
            &mut [&mut train],
            || Ok(self.metric(&learner, "learner_updates_total")? >= 1.0),
        )?;
        let reading = || -> anyhow::Result<[f64; 3]> {
            Ok([
                self.metric(&replay, "replay_inserts_total")?,
                self.metric(&replay, "replay_sampled_total")?,
                self.metric(&learner, "learner_updates_total")?,
            ])
        };
        let (start, before) = (Instant::now(), reading()?);
        self.sleep(self.window, &mut [&mut train])?;
        let after = reading()?;
        let window_s = start.elapsed().as_secs_f64();
        let [inserts, sampled, updates] = [0, 1, 2].map(|i| after[i] - before[i]);
        // The launcher stops the actors (each ends its episode), the learner, the replay.
        let last = train.stop(Duration::from_secs(120))?;
        Ok(TrainRun {
            env_steps_per_s: inserts / window_s,
            updates_per_s: updates / window_s,
            samples_per_insert: if inserts > 0.0 {
                sampled / inserts
            } else {
                0.0
            },
            window_s,
            summary: last.and_then(|line| serde_json::from_str(&line).ok()),
        })
    }

    /// The replay's and the learner's metrics addresses of a launched run, from its
    /// `prometheus-targets.json`.
    pub(super) fn role_addresses(
        &self,
        targets: &Path,
        train: &mut Proc,
    ) -> anyhow::Result<(String, String)> {
        let mut found = (None, None);
        self.wait_for(
            "replay and learner metrics",
            Duration::from_secs(120),
            &mut [train],
            || {
                let Ok(text) = std::fs::read_to_string(targets) else {
                    return Ok(false);
                };
                let groups: Vec<Value> = serde_json::from_str(&text).unwrap_or_default();
                let addr = |role: &str| {
                    groups
                        .iter()
                        .find(|g| g["labels"]["role"] == role)
                        .and_then(|g| g["targets"][0].as_str())
                        .map(str::to_string)
                };
                found = (addr("replay"), addr("learner"));
                Ok(found.0.is_some() && found.1.is_some())
            },
        )?;
        Ok((found.0.expect("found"), found.1.expect("found")))
    }
}

impl TrainRun {
    fn to_json(&self, configured: f64) -> Value {
        let summary = self.summary.as_ref().map(|s| {
            let rate = |key: &str| Some(s[key].as_f64()? / s["wall_s"].as_f64()?);
            json!({
                "env_steps": s["env_steps"],
                "updates": s["updates"],
                "wall_s": s["wall_s"],
                "env_steps_per_s": rate("env_steps"),
                "updates_per_s": rate("updates"),
            })
        });
        json!({
            "env_steps_per_s": self.env_steps_per_s,
            "updates_per_s": self.updates_per_s,
            "window_s": self.window_s,
            "samples_per_insert_window": self.samples_per_insert,
            "replay_ratio_error_window": (self.samples_per_insert - configured).abs() / configured,
            "summary": summary,
        })
    }
}
