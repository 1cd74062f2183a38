//! What the remote-role process tests share: run directories, the head (`unload
//! train --zenoh-listen`), remote roles with an empty /dev/shm of their own (and a
//! network namespace of their own where `ip netns` works), metrics scraped from the
//! run's `prometheus-targets.json`, and polling with deadlines. Each test crate uses
//! a part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// A process killed when the test ends.
pub use unload_launcher::supervisor::ChildGuard as Proc;
use unload_launcher::supervisor::RoleKind;
use unload_launcher::supervisor::inspect::run_processes;
use unload_launcher::supervisor::metric_sum;
use unload_launcher::training_config::TrainConfig;
use unload_launcher::zenoh_link::{CertRole, ZenohLink};
use unload_remote::wire::Refusal;
use zenoh::Wait;

pub const UNLOAD: &str = env!("CARGO_BIN_EXE_unload");

/// The launcher tests' small config, with short remote timeouts.
pub fn write_config(dir: &Path, change: impl FnOnce(&mut TrainConfig)) {
    let config = super::small_quick_config(|c| {
        c.remote.weights_every_steps = 10;
        c.remote.actor_timeout_s = 3;
        c.remote.request_timeout_s = 20;
        change(c);
    });
    std::fs::write(dir.join("train.toml"), config).unwrap();
}

pub fn free_port(host: &str) -> u16 {
    std::net::TcpListener::bind((host, 0))
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A network namespace joined to this one by a veth pair (removed on drop), or
/// `None` where `ip netns` cannot be used (then the remote actor runs on loopback).
pub struct Netns {
    /// Its name.
    pub name: String,
}

pub const HEAD_IP: &str = "10.213.0.1";
pub const REMOTE_IP: &str = "10.213.0.2";

impl Netns {
    /// Creates one, or says why not and gives `None`.
    pub fn create() -> Option<Self> {
        let name = format!("unload-t{}", std::process::id());
        let host_veth = format!("uh{}", std::process::id() % 100_000);
        let ns_veth = format!("ur{}", std::process::id() % 100_000);
        let ns = Self { name: name.clone() };
        let steps: Vec<Vec<String>> = vec![
            vec!["netns".into(), "add".into(), name.clone()],
            vec![
                "link", "add", &host_veth, "type", "veth", "peer", "name", &ns_veth,
            ]
            .into_iter()
            .map(String::from)
            .collect(),
            vec!["link", "set", &ns_veth, "netns", &name]
                .into_iter()
                .map(String::from)
                .collect(),
            vec!["addr", "add", &format!("{HEAD_IP}/30"), "dev", &host_veth]
                .into_iter()
                .map(String::from)
                .collect(),
            vec!["link", "set", &host_veth, "up"]
                .into_iter()
                .map(String::from)
                .collect(),
            vec![
                "-n",
                &name,
                "addr",
                "add",
                &format!("{REMOTE_IP}/30"),
                "dev",
                &ns_veth,
            ]
            .into_iter()
            .map(String::from)
            .collect(),
            vec!["-n", &name, "link", "set", &ns_veth, "up"]
                .into_iter()
                .map(String::from)
                .collect(),
            vec!["-n", &name, "link", "set", "lo", "up"]
                .into_iter()
                .map(String::from)
                .collect(),
        ];
        for step in steps {
            let ok = Command::new("ip")
                .args(&step)
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if !ok {
                eprintln!(
                    "ip {} failed: running the remote actor on loopback",
                    step.join(" ")
                );
                return None;
            }
        }
        Some(ns)
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        // Deleting the namespace deletes its veth end, and with it the pair.
        let _ = Command::new("ip")
            .args(["netns", "del", &self.name])
            .status();
    }
}

/// A fresh run directory `name` with the test config (a quarter of an update per env
/// step: the actors set the pace), and a head started with `extra` arguments on the
/// address a peer in `netns` reaches (loopback without one): the directory, that
/// address, the Zenoh port and the head.
pub fn run_head(
    name: &str,
    netns: Option<&Netns>,
    extra: &[&str],
) -> (PathBuf, &'static str, u16, Proc) {
    run_head_with(name, netns, extra, super::few_updates)
}

/// [`run_head`] with `change` applied to the test config instead.
pub fn run_head_with(
    name: &str,
    netns: Option<&Netns>,
    extra: &[&str],
    change: impl FnOnce(&mut TrainConfig),
) -> (PathBuf, &'static str, u16, Proc) {
    let dir = super::fresh_dir(&format!("remote-{name}"));
    write_config(&dir, change);
    make_certs(&dir, &["--first-id", "100", "--actors", "4", "--learner"]);
    let host = if netns.is_some() {
        HEAD_IP
    } else {
        "127.0.0.1"
    };
    let port = free_port(host);
    let head = start_head(&dir, host, port, "100000", extra);
    (dir, host, port, head)
}

/// The run's credentials in `dir/tls` (`unload certs` with `roles`): the head's for
/// loopback and [`HEAD_IP`] and the roles' (added with the same CA when `dir/tls`
/// holds credentials).
pub fn make_certs(dir: &Path, roles: &[&str]) {
    let status = Command::new(UNLOAD)
        .args(["certs", "--out", "tls", "--head-name", "127.0.0.1"])
        .args(["--head-name", HEAD_IP])
        .args(roles)
        .current_dir(dir)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "unload certs failed");
}

/// A remote role's link arguments: `quic/HOST:PORT` with the run's credentials.
fn tls_args(dir: &Path, head: &str, port: u16) -> String {
    format!("quic/{head}:{port} --tls {}", dir.join("tls").display())
}

/// `unload train --zenoh-listen quic/HOST:PORT` with the credentials of `dir/tls`, one
/// local actor, with `extra` arguments.
pub fn start_head(dir: &Path, host: &str, port: u16, steps: &str, extra: &[&str]) -> Proc {
    let stderr = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("head.stderr"))
        .unwrap();
    let stdout = std::fs::File::create(dir.join("head.stdout")).unwrap();
    let mut command = Command::new(UNLOAD);
    command
        .args([
            "train",
            "--config",
            "train.toml",
            "--out",
            "run",
            "--json",
            "--actors",
            "1",
        ])
        .args([
            "--steps",
            steps,
            "--zenoh-listen",
            &format!("quic/{host}:{port}"),
            "--tls",
            "tls",
        ])
        .args(extra)
        .current_dir(dir)
        .stdout(stdout)
        .stderr(stderr);
    Proc(command.spawn().unwrap())
}

/// `unload actor --zenoh-connect` as actor `id`, with an empty /dev/shm of its own
/// (and in `netns` when given); its metrics on the namespace's address.
pub fn start_remote(dir: &Path, netns: Option<&Netns>, head: &str, port: u16, id: u32) -> Proc {
    let actor = format!(
        "actor --zenoh-connect {} --id {id} --seed 7 --state {} --metrics-addr {}:0 --wait-s 90",
        tls_args(dir, head, port),
        dir.join(format!("remote-{id}.json")).display(),
        remote_host(netns)
    );
    isolated(dir, netns, &format!("remote-{id}"), &actor)
}

/// The address a role in `netns` (loopback without one) serves on.
pub fn remote_host(netns: Option<&Netns>) -> &'static str {
    if netns.is_some() {
        REMOTE_IP
    } else {
        "127.0.0.1"
    }
}

/// `unload ARGS` with an empty /dev/shm of its own (it cannot use iceoryx2), in
/// `netns` when given; its stderr appended to `dir/NAME.stderr`.
pub fn isolated(dir: &Path, netns: Option<&Netns>, name: &str, args: &str) -> Proc {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(format!("{name}.stderr")))
        .unwrap();
    let shell = format!("mount -t tmpfs none /dev/shm && exec {UNLOAD} {args}");
    let mut command = match netns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args([
                "netns",
                "exec",
                &ns.name,
                "unshare",
                "--mount",
                "--propagation",
                "private",
            ]);
            c
        }
        None => {
            let mut c = Command::new("unshare");
            c.args(["--mount", "--propagation", "private"]);
            c
        }
    };
    command
        .args(["sh", "-c", &shell])
        .stdout(Stdio::null())
        .stderr(log);
    Proc(command.spawn().unwrap())
}

/// Metric `name` of `role` in the head's run (`dir/run`), summed over its label sets.
pub fn metric(dir: &Path, role: &str, name: &str) -> Option<f64> {
    super::metric(&dir.join("run"), role, name)
}

/// The bridge answers its /metrics and has refused no message as malformed.
pub fn assert_no_malformed_message(dir: &Path) {
    let body = super::target(&dir.join("run"), "bridge")
        .and_then(|addr| super::http_get(&addr, "/metrics").ok())
        .expect("the bridge's /metrics does not answer");
    assert!(
        metric_sum(&body, "bridge_remote_actors").is_some(),
        "the bridge's /metrics has no bridge_remote_actors:\n{body}"
    );
    let malformed = body
        .lines()
        .find_map(|l| l.strip_prefix("bridge_refused_total{reason=\"malformed\"}"));
    assert!(
        malformed.is_none_or(|v| v.trim() == "0"),
        "malformed messages: {malformed:?}"
    );
}

pub fn labelled(dir: &Path, role: &str, series: &str) -> Option<f64> {
    let body = super::http_get(&super::target(&dir.join("run"), role)?, "/metrics").ok()?;
    body.lines()
        .find_map(|l| l.strip_prefix(series)?.trim().parse().ok())
}

pub fn wait_for<T>(limit: Duration, what: &str, dir: &Path, ready: impl FnMut() -> Option<T>) -> T {
    super::wait_for_or_show(limit, what, || logs(dir), ready)
}

/// The test's own logs in `dir` and the bridge's.
fn logs(dir: &Path) -> String {
    let mut logs = String::new();
    let files = std::fs::read_dir(dir).unwrap().flatten().map(|e| e.path());
    for path in files.chain([dir.join("run/logs/bridge.log")]) {
        if path
            .extension()
            .is_some_and(|e| e == "stderr" || e == "log")
        {
            let text = std::fs::read_to_string(&path).unwrap_or_default();
            logs += &format!("--- {}\n{text}\n", path.display());
        }
    }
    logs
}

/// Asserts that the head in `dir` runs on with no role restarted, and that the
/// bridge's log says each of `said`.
pub fn assert_ran_on(head: &mut Proc, dir: &Path, said: &[&str]) {
    assert!(still_running(head), "the head stopped");
    assert_eq!(
        metric(dir, "launcher", "launcher_restarts_total").unwrap_or(0.0),
        0.0
    );
    let log = std::fs::read_to_string(dir.join("run/logs/bridge.log")).unwrap();
    for text in said {
        assert!(
            log.contains(text),
            "{text:?} not in the bridge's log:\n{log}"
        );
    }
}

/// Sends SIGTERM to `proc` and waits at most `limit` for it to exit: how long it took,
/// or `None` if it still runs.
pub fn stop_within(proc: &mut Proc, limit: Duration) -> Option<Duration> {
    let pid = proc.0.id().to_string();
    let sent = std::time::Instant::now();
    assert!(
        Command::new("kill")
            .args(["-TERM", &pid])
            .status()
            .unwrap()
            .success()
    );
    while sent.elapsed() < limit {
        if proc.0.try_wait().unwrap().is_some() {
            return Some(sent.elapsed());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

pub fn still_running(head: &mut Proc) -> bool {
    head.0.try_wait().unwrap().is_none()
}
/// Whether any process of the run in `dir/run` lives.
pub fn run_processes_alive(dir: &Path) -> bool {
    !run_processes(&dir.join("run")).is_empty()
}

/// The live processes of role `role` of the run in `dir/run`.
pub fn run_pids(dir: &Path, role: RoleKind) -> Vec<u32> {
    run_processes(&dir.join("run"))
        .into_iter()
        .filter_map(|(r, pid)| (r == role).then_some(pid))
        .collect()
}

/// A hostile client: a Zenoh session of its own with a certificate of the run,
/// speaking the wire format by hand.
pub struct Hostile {
    session: zenoh::Session,
    timeout: Duration,
}

impl Hostile {
    /// Connects to the head on loopback `port` as `role`, with its certificate in
    /// `dir/tls`.
    pub fn connect(dir: &Path, port: u16, role: CertRole) -> Self {
        let endpoint = format!("quic/127.0.0.1:{port}");
        let link = ZenohLink::parse(&endpoint, Some(&dir.join("tls")), false, role).unwrap();
        let session = unload_remote::connect(&link, role, Duration::from_secs(60)).unwrap();
        Self {
            session,
            timeout: Duration::from_secs(20),
        }
    }

    /// Connects as `role` to the head on loopback `port` over `link` (with `tls` for a
    /// `quic/` one), waiting at most `wait`.
    pub fn try_connect(
        port: u16,
        protocol: &str,
        tls: Option<&Path>,
        role: CertRole,
        wait: Duration,
    ) -> anyhow::Result<Self> {
        let endpoint = format!("{protocol}/127.0.0.1:{port}");
        let link = ZenohLink::parse(&endpoint, tls, false, role)?;
        Ok(Self {
            session: unload_remote::connect(&link, role, wait)?,
            timeout: Duration::from_secs(20),
        })
    }

    /// Declares a queryable on `key` (under the prefix) that answers `answer`.
    pub fn answer_as_head(&self, key: &str, answer: &'static [u8]) -> zenoh::query::Queryable<()> {
        self.session
            .declare_queryable(unload_remote::key(key))
            .callback(move |query| {
                let _ = query.reply(query.key_expr().clone(), answer).wait();
            })
            .wait()
            .unwrap()
    }

    /// Every answer to one request to `key` within the timeout (refusals left out).
    pub fn answers(&self, key: &str) -> Vec<Vec<u8>> {
        let replies = self
            .session
            .get(unload_remote::key(key))
            .timeout(self.timeout)
            .wait()
            .unwrap();
        let mut answers = Vec::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.into_result() {
                answers.push(sample.payload().to_bytes().into_owned());
            }
        }
        answers
    }

    /// This client, waiting at most `timeout` for each answer.
    pub fn patience(self, timeout: Duration) -> Self {
        Self { timeout, ..self }
    }

    /// The answer (Ok bytes) or refusal code of one request to `key` (under the
    /// prefix); `Err(None)` when nothing answers in time.
    pub fn ask(&self, key: &str, payload: Vec<u8>) -> Result<Vec<u8>, Option<Refusal>> {
        let replies = self
            .session
            .get(unload_remote::key(key))
            .payload(payload)
            .timeout(self.timeout)
            .wait()
            .unwrap();
        let reply = replies.recv().map_err(|_| None)?;
        match reply.into_result() {
            Ok(sample) => Ok(sample.payload().to_bytes().into_owned()),
            Err(e) => Err(Refusal::parse(&e.payload().to_bytes()).0),
        }
    }
}
