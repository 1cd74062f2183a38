//! The replay-alone phase: idle CPU and send-to-insert latency of one replay process.

use super::*;

impl Bench {
    /// An `unload replay` process of `exe` (rate limiter off): the CPU it takes with no
    /// peer, then the time from one actor's send of a chunk until the replay confirms
    /// it has it (`IpcSink::flush`), [`LATENCY_SENDS`] times, a chunk every
    /// [`LATENCY_GAP`] as an actor between decisions. The actor is `exe replay-actor`,
    /// so each build is measured with its own wire protocol.
    pub(super) fn replay_alone(&self, exe: &Path, label: &str) -> anyhow::Result<Value> {
        // No learner asks for batches; with no tolerance limit every insert is let in.
        let capacity = ReplayConfig::default().replay.capacity;
        let overrides = format!("[rate_limiter]\nmin_size = {capacity}\ntolerance = inf\n");
        let path = self.dir.0.join(format!("replay-{label}.toml"));
        std::fs::write(&path, &overrides)
            .with_context(|| format!("cannot write {}", path.display()))?;
        let mut config = ReplayConfig::from_toml_str(&overrides)?;
        config.service.name = format!("unload-bench/system-{}-{label}", std::process::id());
        let config_arg = path.to_str().context("temp path is not UTF-8")?;
        let service = ["--config", config_arg, "--name", &config.service.name];
        let mut replay = Proc::spawn(
            exe,
            &format!("replay-{label}"),
            &[
                &["replay"][..],
                &service,
                &["--snapshot", "", "--metrics-addr", "127.0.0.1:0"],
            ]
            .concat(),
            self.dir.0.join(format!("replay-{label}.log")),
        )?;
        replay.metrics_addr(self)?;
        let result = self.idle_and_latency(exe, label, &service, &mut replay);
        replay.stop(Duration::from_secs(10))?;
        if let Err(error) = cleanup_stale(&config) {
            progress(format_args!(
                "cannot clean up the replay's services: {error:#}"
            ));
        }
        let (idle, mut latencies) = result?;
        latencies.sort_by(f64::total_cmp);
        // Nearest rank: the smallest value at or above 99 % of them.
        let p99 = latencies[(latencies.len() * 99).div_ceil(100).saturating_sub(1)];
        let p50 = median(&mut latencies);
        progress(format_args!(
            "replay alone ({label} build): idle {idle:.4} of a core, send to insert p50 {p50:.3} ms, p99 {p99:.3} ms"
        ));
        Ok(json!({
            "exe": exe.display().to_string(),
            "idle_core_share": idle,
            "send_to_insert_p50_ms": p50,
            "send_to_insert_p99_ms": p99,
            "sends": latencies.len(),
        }))
    }

    pub(super) fn idle_and_latency(
        &self,
        exe: &Path,
        label: &str,
        service: &[&str],
        replay: &mut Proc,
    ) -> anyhow::Result<(f64, Vec<f64>)> {
        let idle = self.idle_core_share(replay)?;
        let (sends, gap_us) = (
            LATENCY_SENDS.to_string(),
            LATENCY_GAP.as_micros().to_string(),
        );
        let mut actor = Proc::spawn(
            exe,
            &format!("replay-actor-{label}"),
            &[
                &["replay-actor"][..],
                service,
                &[
                    "--actor-id",
                    "0",
                    "--episodes",
                    &sends,
                    "--steps",
                    "4",
                    "--chunk",
                    "4",
                ],
                &["--pause-us", &gap_us, "--flush-each"],
            ]
            .concat(),
            self.dir.0.join(format!("replay-actor-{label}.log")),
        )?;
        while actor.child.try_wait()?.is_none() {
            self.sleep(POLL, &mut [&mut *replay])?;
        }
        let status = actor.child.wait()?;
        anyhow::ensure!(
            status.success(),
            "{} failed ({status}); the end of its log:\n{}",
            actor.name,
            actor.log_tail()
        );
        let line = actor
            .stop(Duration::from_secs(1))?
            .context("replay-actor printed nothing")?;
        let report: Value = serde_json::from_str(&line)
            .with_context(|| format!("replay-actor printed {line:?}, not JSON"))?;
        let latencies: Vec<f64> = report["send_to_insert_ms"]
            .as_array()
            .context("replay-actor's report has no send_to_insert_ms")?
            .iter()
            .filter_map(Value::as_f64)
            .collect();
        anyhow::ensure!(
            latencies.len() == LATENCY_SENDS,
            "replay-actor reported {} latencies, not {LATENCY_SENDS}: was it built with --flush-each?",
            latencies.len()
        );
        Ok((idle, latencies))
    }

    /// CPU seconds per second that `replay` takes with no peer, after 2 s of start-up,
    /// over the window (at most [`IDLE_WINDOW`]).
    pub(super) fn idle_core_share(&self, replay: &mut Proc) -> anyhow::Result<f64> {
        let window = self.window.min(IDLE_WINDOW);
        progress(format_args!(
            "idle replay: its CPU over {} s",
            window.as_secs_f64()
        ));
        self.sleep(Duration::from_secs(2), &mut [&mut *replay])?;
        let (before, start) = (replay.cpu_seconds()?, Instant::now());
        self.sleep(window, &mut [&mut *replay])?;
        Ok((replay.cpu_seconds()? - before) / start.elapsed().as_secs_f64())
    }
}
