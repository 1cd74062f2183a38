//! The actor-scaling phase: decisions/s of 1 and 2 actor processes over one replay.

use super::*;

/// One actor-scaling run: several actor processes over one replay.
pub(super) struct ActorsRun {
    /// Transitions the replay inserted per second.
    decisions_per_s: f64,
    /// Per actor: fraction of its wall time spent in `sink.send`.
    ipc_share: Vec<f64>,
    /// Per actor: CPU seconds per second (1 = a whole core).
    actor_core_share: Vec<f64>,
    /// The replay's CPU seconds per second.
    replay_core_share: f64,
    /// Seconds of the window.
    window_s: f64,
}

impl Bench {
    /// Decisions/s of 1 and 2 actor processes (network policy, then uniform random)
    /// over one replay with the rate limiter off; no learner: the bench publishes
    /// the weights once. Returns the scaling efficiency and the send share.
    pub(super) fn actor_scaling(&self) -> anyhow::Result<(Value, Value)> {
        let mut config = TrainConfig::preset("quick")?;
        config.replay.rate_limiter.tolerance = f64::INFINITY;
        // No learner asks for batches; with no tolerance limit every insert is let in.
        config.replay.rate_limiter.min_size = config.replay.replay.capacity;
        config.replay.service.name = format!("unload-bench/system-{}", std::process::id());
        config.replay.service.snapshot_path = PathBuf::new();
        config.schedule.random_steps = 0;
        config.validate()?;
        let network = self.write_config("actors-network.toml", &config)?;
        config.schedule.random_steps = u64::from(u32::MAX);
        let random = self.write_config("actors-random.toml", &config)?;
        let result = self.scaling_runs(&config, &network, &random);
        if let Err(error) = cleanup_stale(&config.replay) {
            progress(format_args!(
                "cannot clean up the replay's services: {error:#}"
            ));
        }
        let [one, two, random_one, random_two] = result?;
        let efficiency = |one: &ActorsRun, two: &ActorsRun| {
            (one.decisions_per_s > 0.0).then(|| two.decisions_per_s / (2.0 * one.decisions_per_s))
        };
        let mut scaling = barred(efficiency(&one, &two), ">= 0.9", |v| v >= SCALING_BAR);
        scaling["decisions_per_s_1_actor"] = json!(one.decisions_per_s);
        scaling["decisions_per_s_2_actors"] = json!(two.decisions_per_s);
        scaling["window_s"] = json!([one.window_s, two.window_s]);
        scaling["actor_core_share"] = json!([one.actor_core_share, two.actor_core_share]);
        scaling["replay_core_share"] = json!([one.replay_core_share, two.replay_core_share]);
        scaling["random_policy"] = json!({
            "value": efficiency(&random_one, &random_two),
            "decisions_per_s_1_actor": random_one.decisions_per_s,
            "decisions_per_s_2_actors": random_two.decisions_per_s,
            "window_s": [random_one.window_s, random_two.window_s],
            "actor_core_share": [random_one.actor_core_share, random_two.actor_core_share],
            "replay_core_share": [random_one.replay_core_share, random_two.replay_core_share],
        });
        let max_share = |runs: &[&ActorsRun]| {
            runs.iter()
                .flat_map(|r| r.ipc_share.iter().copied())
                .reduce(f64::max)
        };
        let mut share = barred(max_share(&[&one, &two]), "<= 0.05", |v| v <= IPC_SHARE_BAR);
        share["per_actor_1_actor"] = json!(one.ipc_share);
        share["per_actor_2_actors"] = json!(two.ipc_share);
        share["random_policy"] = json!(max_share(&[&random_one, &random_two]));
        Ok((scaling, share))
    }

    pub(super) fn scaling_runs(
        &self,
        config: &TrainConfig,
        network: &str,
        random: &str,
    ) -> anyhow::Result<[ActorsRun; 4]> {
        progress("actor scaling: starting a replay process and publishing weights");
        let mut replay = self.spawn(
            "replay",
            &[
                "replay",
                "--train-config",
                network,
                "--metrics-addr",
                "127.0.0.1:0",
            ],
        )?;
        let replay_addr = replay.metrics_addr(self)?;
        let weights = Learner::new(config.learner.clone())?.policy_weights()?;
        let _publisher = Threads::publisher(config.replay.service.clone(), weights)?;
        let short = (self.window / 3).max(Duration::from_secs(1));
        let mut run = |what: &str, config: &str, ids: &[u32], window: Duration| {
            progress(format_args!(
                "actor scaling: {what}, {} s window",
                window.as_secs_f64()
            ));
            self.actors(config, ids, window, &mut replay, &replay_addr)
        };
        let runs = [
            run("1 actor, network policy", network, &[0], self.window)?,
            run("2 actors, network policy", network, &[1, 2], self.window)?,
            run("1 actor, uniform random", random, &[3], short)?,
            run("2 actors, uniform random", random, &[4, 5], short)?,
        ];
        replay.stop(Duration::from_secs(10))?;
        Ok(runs)
    }

    /// Starts actors `ids`, waits until each has sent transitions, measures the
    /// replay's inserts and each actor's send time over `window`, stops them.
    pub(super) fn actors(
        &self,
        config: &str,
        ids: &[u32],
        window: Duration,
        replay: &mut Proc,
        replay_addr: &str,
    ) -> anyhow::Result<ActorsRun> {
        let mut actors = Vec::new();
        for id in ids {
            let id = id.to_string();
            actors.push(self.spawn(
                &format!("actor-{id}"),
                &[
                    "actor",
                    "--config",
                    config,
                    "--id",
                    &id,
                    "--seed",
                    &id,
                    "--wait-s",
                    "60",
                    "--metrics-addr",
                    "127.0.0.1:0",
                ],
            )?);
        }
        let addrs = actors
            .iter_mut()
            .map(|a| a.metrics_addr(self))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut procs: Vec<&mut Proc> = actors.iter_mut().collect();
        procs.push(replay);
        self.wait_for(
            "first transitions",
            Duration::from_secs(120),
            &mut procs,
            || {
                for addr in &addrs {
                    if self.metric(addr, "actor_env_steps_total")? < 1.0 {
                        return Ok(false);
                    }
                }
                Ok(true)
            },
        )?;
        let actor_reading = |addr: &str| -> anyhow::Result<(Instant, f64)> {
            Ok((
                Instant::now(),
                self.metric(addr, "actor_send_seconds_total")?,
            ))
        };
        let (start, inserts) = (
            Instant::now(),
            self.metric(replay_addr, "replay_inserts_total")?,
        );
        let before = addrs
            .iter()
            .map(|a| actor_reading(a))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let cpu_before = procs
            .iter()
            .map(|p| p.cpu_seconds())
            .collect::<anyhow::Result<Vec<_>>>()?;
        self.sleep(window, &mut procs)?;
        let inserted = self.metric(replay_addr, "replay_inserts_total")? - inserts;
        let window_s = start.elapsed().as_secs_f64();
        // Actors first, the replay last (as in `procs`).
        let core_share = procs
            .iter()
            .zip(cpu_before)
            .map(|(p, before)| Ok((p.cpu_seconds()? - before) / window_s))
            .collect::<anyhow::Result<Vec<f64>>>()?;
        let mut ipc_share = Vec::new();
        for (addr, (t0, sent0)) in addrs.iter().zip(before) {
            let (t1, sent1) = actor_reading(addr)?;
            ipc_share.push((sent1 - sent0) / t1.duration_since(t0).as_secs_f64());
        }
        drop(procs);
        for actor in actors {
            actor.stop(Duration::from_secs(5))?;
        }
        let (replay_core_share, actor_core_share) =
            core_share.split_last().expect("the replay is in procs");
        Ok(ActorsRun {
            decisions_per_s: inserted / window_s,
            ipc_share,
            actor_core_share: actor_core_share.to_vec(),
            replay_core_share: *replay_core_share,
            window_s,
        })
    }
}
