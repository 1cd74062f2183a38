//! The weights phase: the paper network from one publisher to the actors' policies.

use super::*;

impl Bench {
    /// The paper network's weights from one publisher to [`SUBSCRIBERS`] subscriber
    /// threads, each with an actor's policy: time from the start of `publish` until
    /// every policy acts with the version, over [`PUBLISHES`] versions after a warm-up.
    /// Then the same with the payload decoded into new weights first and those loaded
    /// (`WeightsSource::newer_than` + `ActorPolicy::set_weights`), in the same run.
    pub(super) fn weights_broadcast(&self) -> anyhow::Result<Value> {
        let mut config = ReplayConfig::default();
        config.service.name = format!("unload-bench/system-{}-weights", std::process::id());
        let learner_config = TrainConfig::preset("paper")?.learner;
        let learner = Learner::new(learner_config.clone())?;
        let weights = learner.policy_weights()?;
        let params = learner.architecture().param_count();
        drop(learner);
        let mut policy = ActorPolicy::new(&learner_config, &weights)?;
        let (mut encode, mut load, mut copying_load, mut bytes) =
            (Vec::new(), Vec::new(), Vec::new(), 0);
        for _ in 0..3 {
            let start = Instant::now();
            let encoded = weights.to_bytes();
            encode.push(start.elapsed().as_secs_f64() * 1e3);
            let checksum = Some(crc32fast::hash(&encoded));
            let start = Instant::now();
            policy.set_weights_encoded(&EncodedWeights::parse(&encoded)?, checksum)?;
            load.push(start.elapsed().as_secs_f64() * 1e3);
            let start = Instant::now();
            policy.set_weights(&PolicyWeights::from_bytes(&encoded)?)?;
            copying_load.push(start.elapsed().as_secs_f64() * 1e3);
            bytes = encoded.len();
        }
        drop(policy);
        let run = |in_place: bool| {
            let result = self.broadcast(&config.service, &learner_config, &weights, in_place);
            if let Err(error) = cleanup_stale(&config) {
                progress(format_args!(
                    "cannot clean up the weights service: {error:#}"
                ));
            }
            result
        };
        let (mut latencies, mut publishes) = run(true)?;
        progress("weights broadcast: the same, decoded into new weights first");
        let (mut copying, _) = run(false)?;
        let max = latencies.iter().copied().fold(0.0, f64::max);
        let p50 = median(&mut latencies);
        let mut value = barred(Some(p50), "<= 50", |v| v <= BROADCAST_BAR_MS);
        value["max_ms"] = json!(max);
        value["publish_call_p50_ms"] = json!(median(&mut publishes));
        value["encode_ms"] = json!(median(&mut encode));
        value["load_ms"] = json!(median(&mut load));
        value["copying_path"] = json!({
            "p50_ms": median(&mut copying),
            "load_ms": median(&mut copying_load),
        });
        value["subscribers"] = json!(SUBSCRIBERS);
        value["publishes"] = json!(PUBLISHES);
        value["params"] = json!(params);
        value["bytes"] = json!(bytes);
        Ok(value)
    }

    /// Milliseconds until all subscribers' policies act with each version, and of each
    /// publish call.
    pub(super) fn broadcast(
        &self,
        service: &ServiceConfig,
        learner: &LearnerConfig,
        weights: &PolicyWeights,
        in_place: bool,
    ) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
        let mut out = IpcWeightsOut::open(service)?;
        let (sender, received) = mpsc::channel::<anyhow::Result<(usize, u64, Instant)>>();
        let mut threads = Threads::default();
        for i in 0..SUBSCRIBERS {
            let (service, sender, stop) = (service.clone(), sender.clone(), threads.stop.clone());
            let (learner, weights) = (learner.clone(), weights.clone());
            threads.spawn(move || {
                let poll = || -> anyhow::Result<()> {
                    let mut policy = ActorPolicy::new(&learner, &weights)?;
                    drop(weights);
                    let input = IpcWeightsIn::open(&service)?;
                    while !stop.load(Ordering::Relaxed) {
                        let loaded = if in_place {
                            input.load_newer(&mut policy)?
                        } else {
                            match input.newer_than(policy.version())? {
                                Some(weights) => policy.set_weights(&weights).map(|()| true)?,
                                None => false,
                            }
                        };
                        if loaded {
                            let _ = sender.send(Ok((i, policy.version(), Instant::now())));
                        } else {
                            std::thread::sleep(Duration::from_micros(100));
                        }
                    }
                    Ok(())
                };
                if let Err(error) = poll() {
                    let _ = sender.send(Err(error));
                }
            })?;
        }
        let (mut latencies, mut publishes) = (Vec::new(), Vec::new());
        // Version 1 warms up (the publisher is created, late subscribers connect).
        for version in 1..=PUBLISHES + 1 {
            let mut next = weights.clone();
            next.version = version;
            let start = Instant::now();
            out.publish(next)?;
            let published = start.elapsed();
            let mut seen: [Option<Instant>; SUBSCRIBERS] = [None; SUBSCRIBERS];
            while seen.iter().any(Option::is_none) {
                out.serve_late_joiners();
                match received.recv_timeout(Duration::from_millis(5)) {
                    Ok(Ok((i, v, at))) if v == version => seen[i] = Some(at),
                    Ok(Ok(_)) => {}
                    Ok(Err(error)) => return Err(error.context("a weights subscriber failed")),
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        anyhow::ensure!(!self.shutdown.requested(), "interrupted");
                        anyhow::ensure!(
                            start.elapsed() < Duration::from_secs(30),
                            "weights version {version} did not reach all {SUBSCRIBERS} subscribers within 30 s"
                        );
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        anyhow::bail!("the weights subscribers are gone")
                    }
                }
            }
            if version > 1 {
                let last = seen.iter().flatten().max().expect("all seen");
                latencies.push(last.duration_since(start).as_secs_f64() * 1e3);
                publishes.push(published.as_secs_f64() * 1e3);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok((latencies, publishes))
    }
}
