//! The live half of `unload bench transport`: [`SENDERS`] remote senders (the remote
//! actor's own [`ZenohSink`] and [`ZenohWeightsIn`], each with its own Zenoh session)
//! over loopback through a real bridge ([`run_bridge`]) into a real replay service
//! (iceoryx2 [`IpcServer`]), on QUIC with mutual TLS and on plain TCP, against the same number
//! of iceoryx2 senders ([`IpcSink`]) into a fresh replay, in one run: transitions/s, transitions the replay counts
//! lost, bytes per transition on the wire, and the time to fetch the paper network's
//! weights. Senders and services are threads of this process; the replay's rate
//! limiter is off (nothing samples), so the transport alone is measured.

use std::path::PathBuf;
use std::sync::Arc;
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant, SystemTime};

use serde_json::{Value, json};
use unload_actors::weights_source::{WeightsPublisher, WeightsSource};
use unload_launcher::training_config::TrainConfig;
use unload_launcher::weights_ipc::{IpcWeightsIn, IpcWeightsOut};
use unload_launcher::zenoh_link::{CertRole, Protocol, ZenohLink};
use unload_learner::Learner;
use unload_networks::PolicyWeights;
use unload_remote::bridge::run_bridge;
use unload_remote::credentials::{CertPlan, make_credentials};
use unload_remote::link::HeadLink;
use unload_remote::sink::ZenohSink;
use unload_remote::weights::ZenohWeightsIn;
use unload_replay::transport::ipc::{IpcServer, IpcSink, cleanup_stale};
use unload_replay::{ReplayService, ServerTransport, Shutdown, Transition, TransitionSink};

/// Concurrent senders of each transport.
pub const SENDERS: u32 = 4;
/// Bar of `zenoh_transitions_per_s`.
const RATE_BAR: f64 = 30_000.0;
/// Bar of `zenoh_weights_fetch_ms`.
const FETCH_BAR_MS: f64 = 500.0;
/// Bar of `quic_over_tcp_transitions_per_s`.
const QUIC_RATE_BAR: f64 = 0.8;
/// Bar of `quic_over_tcp_weights_fetch_ms`.
const QUIC_FETCH_BAR: f64 = 1.2;
/// Timed weights fetches (after one warm-up).
const FETCHES: usize = 5;
/// How long a sender, the bridge or a fetch waits for its peer.
const WAIT: Duration = Duration::from_secs(60);
/// Id of the first sender (above every local actor id of the config).
const FIRST_ID: u32 = 100;

/// One transport's figures.
struct Figures {
    transitions_per_s: f64,
    per_sender: f64,
    lost: u64,
    inserts: u64,
    window_s: f64,
}

impl Figures {
    fn json(&self) -> Value {
        json!({
            "transitions_per_s": self.transitions_per_s,
            "transitions_per_s_per_sender": self.per_sender,
            "lost": self.lost,
            "inserted": self.inserts,
            "window_s": self.window_s,
        })
    }
}

/// The quick preset with the rate limiter off, on a service of its own.
fn config(name: &str) -> anyhow::Result<TrainConfig> {
    let mut config = TrainConfig::preset("quick")?;
    config.replay.rate_limiter.tolerance = f64::INFINITY;
    // No learner asks for batches; with no tolerance limit every insert is let in.
    config.replay.rate_limiter.min_size = config.replay.replay.capacity;
    config.replay.service.name = format!("unload-bench/links-{}-{name}", std::process::id());
    config.replay.service.snapshot_path = PathBuf::new();
    config.validate()?;
    Ok(config)
}

/// A replay service thread that returns (inserts, lost) when stopped.
type ReplayThread = JoinHandle<anyhow::Result<(u64, u64)>>;

/// The config of phase `name`, its stop signal, and its replay service thread.
fn start(name: &str) -> anyhow::Result<(TrainConfig, Shutdown, ReplayThread)> {
    let config = config(name)?;
    let (replay, shutdown) = (config.replay.clone(), Shutdown::new());
    let mut transport = IpcServer::bind(&replay)?;
    let stop = shutdown.clone();
    let thread = thread::spawn(move || {
        let served = ReplayService::new(&replay).run(&mut transport, &stop)?;
        Ok((served.counters().inserts, transport.lost()))
    });
    Ok((config, shutdown, thread))
}

/// Runs `senders` (each sends `ts` relabelled with its id, `send_batch` at a time,
/// until `window` is over) and returns the transitions they all delivered and the
/// seconds they took.
fn drive<S: TransitionSink + 'static>(
    ts: &Arc<Vec<Transition>>,
    send_batch: usize,
    window: Duration,
    connect: impl Fn(u32) -> anyhow::Result<S>,
) -> anyhow::Result<(u64, f64)> {
    let mut threads = Vec::new();
    for i in 0..SENDERS {
        let id = FIRST_ID + i;
        let mut sink = connect(id)?;
        let mine: Vec<Transition> = ts
            .iter()
            .map(|t| Transition { actor_id: id, ..*t })
            .collect();
        threads.push(thread::spawn(move || -> anyhow::Result<u64> {
            let start = Instant::now();
            let mut sent = 0u64;
            while start.elapsed() < window {
                for chunk in mine.chunks(send_batch) {
                    sink.send(chunk)?;
                    sent += chunk.len() as u64;
                }
            }
            Ok(sent)
        }));
    }
    let start = Instant::now();
    let mut sent = 0;
    for thread in threads {
        sent += thread
            .join()
            .map_err(|_| anyhow::anyhow!("a sender panicked"))??;
    }
    Ok((sent, start.elapsed().as_secs_f64()))
}

fn figures(sent: u64, seconds: f64, (inserts, lost): (u64, u64)) -> Figures {
    Figures {
        transitions_per_s: sent as f64 / seconds,
        per_sender: sent as f64 / seconds / f64::from(SENDERS),
        lost,
        inserts,
        window_s: seconds,
    }
}

/// Milliseconds of each of [`FETCHES`] calls of `fetch(version)` (after a warm-up
/// call with version 0), sorted.
fn time_fetches(
    mut fetch: impl FnMut(u64) -> anyhow::Result<Arc<PolicyWeights>>,
) -> anyhow::Result<Vec<f64>> {
    fetch(0)?;
    let mut times = Vec::new();
    for version in 1..=FETCHES as u64 {
        let start = Instant::now();
        fetch(version)?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    Ok(times)
}

/// Polls `source` until it holds weights other than `have` (the publisher upkept
/// between polls).
fn poll_until_new(
    source: &impl WeightsSource,
    publisher: &mut IpcWeightsOut,
    have: u64,
) -> anyhow::Result<Arc<PolicyWeights>> {
    let started = Instant::now();
    loop {
        publisher.serve_late_joiners();
        if let Some(weights) = source.newer_than(have)? {
            return Ok(weights);
        }
        anyhow::ensure!(started.elapsed() < WAIT, "no weights within {WAIT:?}");
        thread::sleep(Duration::from_millis(1));
    }
}

/// The paper network's weights (fresh initialisation).
fn paper_weights() -> anyhow::Result<PolicyWeights> {
    Learner::new(TrainConfig::preset("paper")?.learner)?.policy_weights()
}

/// A loopback link of `protocol` for the Zenoh phase `name`: on TLS with fresh
/// credentials (in a directory removed with the returned guard) for the senders.
fn loopback_link(protocol: Protocol, name: &str) -> anyhow::Result<(ZenohLink, TempCredentials)> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let dir = std::env::temp_dir().join(format!("unload-bench-{}-{name}", std::process::id()));
    let guard = TempCredentials(dir.clone());
    let link = match protocol {
        Protocol::Tcp => ZenohLink::parse(
            &format!("tcp/127.0.0.1:{port}"),
            None,
            false,
            CertRole::Head,
        )?,
        Protocol::Quic => {
            let now = SystemTime::now();
            let plan = CertPlan {
                actors: FIRST_ID..FIRST_ID + SENDERS,
                learner: false,
                head_names: vec!["127.0.0.1".into()],
                valid: now - Duration::from_secs(3600)..now + Duration::from_secs(86_400),
            };
            make_credentials(&dir, &plan)?;
            ZenohLink::parse(
                &format!("quic/127.0.0.1:{port}"),
                Some(&dir),
                false,
                CertRole::Head,
            )?
        }
    };
    Ok((link, guard))
}

/// A credentials directory removed on drop.
struct TempCredentials(PathBuf);

impl Drop for TempCredentials {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Zenoh through a bridge on a loopback link of `protocol`: throughput, loss, wire
/// bytes and a weights fetch.
fn zenoh(
    ts: &Arc<Vec<Transition>>,
    window: Duration,
    weights: &PolicyWeights,
    protocol: Protocol,
) -> anyhow::Result<Value> {
    let name = format!("zenoh-{protocol:?}").to_lowercase();
    let (config, shutdown, replay) = start(&name)?;
    let mut publisher = IpcWeightsOut::open(&config.replay.service)?;
    publisher.publish(weights.clone())?;
    let (link, _credentials) = loopback_link(protocol, &name)?;
    let bridge = {
        let (text, link, shutdown) = (config.to_toml()?, link.clone(), shutdown.clone());
        thread::spawn(move || run_bridge(text, &link, false, &shutdown, WAIT))
    };
    let result = (|| -> anyhow::Result<Value> {
        let fetcher = Arc::new(HeadLink::connect(&link, CertRole::Actor(FIRST_ID), WAIT)?);
        let input = ZenohWeightsIn::new(fetcher, &config);
        // A remote actor without weights asks for the newest (published once).
        let fetch = time_fetches(|_| poll_until_new(&input, &mut publisher, u64::MAX))?;
        let bytes_before = wire_bytes();
        let (sent, seconds) = drive(ts, config.schedule.send_batch, window, |id| {
            let link = Arc::new(HeadLink::connect(&link, CertRole::Actor(id), WAIT)?);
            ZenohSink::connect(link, &config, id, String::new(), shutdown.clone(), WAIT)
        })?;
        let bytes = wire_bytes() - bytes_before;
        shutdown.request();
        let counts = join(replay)?;
        Ok(json!({
            "link": protocol_name(protocol),
            "figures": figures(sent, seconds, counts).json(),
            "bytes_per_transition": bytes / sent.max(1) as f64,
            "codec": if config.remote.lz4 { "lz4" } else { "none" },
            "fetch_ms": fetch,
            "fetch_precision": if config.remote.weights_fp32 { "fp32" } else { "bf16" },
        }))
    })();
    shutdown.request();
    let _ = bridge.join();
    let _ = cleanup_stale(&config.replay);
    result
}

/// iceoryx2 straight into the replay, the same senders and weights.
fn iceoryx2(
    ts: &Arc<Vec<Transition>>,
    window: Duration,
    weights: &PolicyWeights,
) -> anyhow::Result<Value> {
    let (config, shutdown, replay) = start("iceoryx2")?;
    let result = (|| -> anyhow::Result<Value> {
        let mut publisher = IpcWeightsOut::open(&config.replay.service)?;
        let input = IpcWeightsIn::open(&config.replay.service)?;
        // A local actor gets each version as it is published: publish, then poll.
        let fetch = time_fetches(|version| {
            publisher.publish(PolicyWeights {
                version,
                ..weights.clone()
            })?;
            poll_until_new(&input, &mut publisher, version.wrapping_sub(1))
        })?;
        let (sent, seconds) = drive(ts, config.schedule.send_batch, window, |_| {
            IpcSink::connect(&config.replay, shutdown.clone(), WAIT)
        })?;
        shutdown.request();
        let counts = join(replay)?;
        Ok(json!({
            "figures": figures(sent, seconds, counts).json(),
            "bytes_per_transition": size_of::<Transition>(),
            "codec": "none (shared memory)",
            "fetch_ms": fetch,
            "fetch_precision": "fp32",
        }))
    })();
    shutdown.request();
    let _ = cleanup_stale(&config.replay);
    result
}

fn protocol_name(protocol: Protocol) -> &'static str {
    match protocol {
        Protocol::Quic => "QUIC, mutual TLS",
        Protocol::Tcp => "plain TCP",
    }
}

fn join(replay: ReplayThread) -> anyhow::Result<(u64, u64)> {
    replay
        .join()
        .map_err(|_| anyhow::anyhow!("the replay thread panicked"))?
}

/// Bytes of chunks the bridge of this process received so far.
fn wire_bytes() -> f64 {
    prometheus::gather()
        .iter()
        .find(|family| family.name() == "bridge_wire_bytes_total")
        .and_then(|family| family.get_metric().first())
        .map_or(0.0, |metric| metric.get_counter().get_value())
}

/// Both transports, side by side, each for `window`, over the transitions `ts`.
pub fn measure(ts: Vec<Transition>, window: Duration) -> anyhow::Result<Value> {
    let ts = Arc::new(ts);
    let weights = paper_weights()?;
    let zenoh_quic = zenoh(&ts, window, &weights, Protocol::Quic)?;
    let zenoh = zenoh(&ts, window, &weights, Protocol::Tcp)?;
    let iceoryx2 = iceoryx2(&ts, window, &weights)?;
    let median = |v: &Value| v["fetch_ms"][FETCHES / 2].as_f64();
    let rate_of = |v: &Value| v["figures"]["transitions_per_s"].as_f64();
    let (rate, fetch) = (rate_of(&zenoh), median(&zenoh));
    let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
    let quic_rate = ratio(rate_of(&zenoh_quic), rate);
    let quic_fetch = ratio(median(&zenoh_quic), fetch);
    Ok(json!({
        "quic_over_tcp_transitions_per_s": quic_rate,
        "quic_over_tcp_transitions_per_s_bar": ">= 0.8",
        "quic_over_tcp_transitions_per_s_met": quic_rate.is_some_and(|r| r >= QUIC_RATE_BAR),
        "quic_over_tcp_weights_fetch_ms": quic_fetch,
        "quic_over_tcp_weights_fetch_ms_bar": "<= 1.2",
        "quic_over_tcp_weights_fetch_ms_met": quic_fetch.is_some_and(|r| r <= QUIC_FETCH_BAR),
        "zenoh_quic_lost": zenoh_quic["figures"]["lost"],
        "senders": SENDERS,
        "weights_bytes_fp32": weights.to_bytes().len(),
        "zenoh_transitions_per_s": rate,
        "zenoh_transitions_per_s_bar": ">= 30000",
        "zenoh_transitions_per_s_met": rate.is_some_and(|r| r >= RATE_BAR),
        "zenoh_lost": zenoh["figures"]["lost"],
        "zenoh_bytes_per_transition": zenoh["bytes_per_transition"],
        "zenoh_codec": zenoh["codec"],
        "zenoh_weights_fetch_ms": fetch,
        "zenoh_weights_fetch_ms_bar": "<= 500",
        "zenoh_weights_fetch_ms_met": fetch.is_some_and(|f| f <= FETCH_BAR_MS),
        "iceoryx2_transitions_per_s": iceoryx2["figures"]["transitions_per_s"],
        "iceoryx2_lost": iceoryx2["figures"]["lost"],
        "iceoryx2_bytes_per_transition": iceoryx2["bytes_per_transition"],
        "iceoryx2_weights_fetch_ms": median(&iceoryx2),
        "zenoh": zenoh,
        "zenoh_quic": zenoh_quic,
        "iceoryx2": iceoryx2,
    }))
}
