//! What the bench holds: child processes, background threads and a temp directory,
//! each cleaned up when dropped.

use super::*;

/// A temp directory removed when dropped.
pub(super) struct TempDir(pub(super) PathBuf);

impl TempDir {
    pub(super) fn new() -> anyhow::Result<Self> {
        let path = std::env::temp_dir().join(format!("unload-bench-system-{}", std::process::id()));
        std::fs::create_dir_all(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self(path))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Background threads that run until dropped (`stop` is set, then they are joined).
#[derive(Default)]
pub(super) struct Threads {
    pub(super) stop: Arc<AtomicBool>,
    handles: Vec<JoinHandle<()>>,
}

impl Threads {
    pub(super) fn spawn(&mut self, body: impl FnOnce() + Send + 'static) -> anyhow::Result<()> {
        let handle = std::thread::Builder::new()
            .spawn(body)
            .context("cannot start a thread")?;
        self.handles.push(handle);
        Ok(())
    }

    /// Publishes `weights` once on `service` and hands them to late subscribers
    /// (actors that start later) until dropped.
    pub(super) fn publisher(
        service: ServiceConfig,
        weights: PolicyWeights,
    ) -> anyhow::Result<Self> {
        let mut threads = Self::default();
        let (published, result) = mpsc::channel();
        let stop = threads.stop.clone();
        threads.spawn(move || {
            let mut out = match IpcWeightsOut::open(&service).and_then(|mut out| {
                out.publish(weights)?;
                Ok(out)
            }) {
                Ok(out) => {
                    let _ = published.send(Ok(()));
                    out
                }
                Err(error) => {
                    let _ = published.send(Err(error));
                    return;
                }
            };
            while !stop.load(Ordering::Relaxed) {
                out.serve_late_joiners();
                std::thread::sleep(Duration::from_millis(20));
            }
        })?;
        result
            .recv_timeout(Duration::from_secs(60))
            .context("the weights publisher did not start")?
            .context("cannot publish the actors' weights")?;
        Ok(threads)
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for handle in self.handles.drain(..) {
            let _ = handle.join();
        }
    }
}

/// A child process, killed and reaped when dropped. Its stderr goes to a log file;
/// the address of a `metrics on http://ADDR/metrics` line to `metrics`.
pub(super) struct Proc {
    pub(super) name: String,
    pub(super) child: ChildGuard,
    log: PathBuf,
    metrics: mpsc::Receiver<String>,
    last_line: Option<JoinHandle<String>>,
}

impl Proc {
    pub(super) fn spawn(
        exe: &Path,
        name: &str,
        args: &[&str],
        log: PathBuf,
    ) -> anyhow::Result<Self> {
        let file =
            File::create(&log).with_context(|| format!("cannot create {}", log.display()))?;
        let child = Command::new(exe)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start {} {}", exe.display(), args.join(" ")))?;
        let (sender, metrics) = mpsc::channel();
        let mut proc = Self {
            name: name.to_string(),
            child: ChildGuard(child),
            log,
            metrics,
            last_line: None,
        };
        let stderr = proc.child.stderr.take().context("stderr")?;
        let stdout = proc.child.stdout.take().context("stdout")?;
        std::thread::Builder::new()
            .spawn(move || {
                copy_stderr(stderr, &mut { file }, |endpoint| {
                    if let Announced::Own(addr) = endpoint {
                        let _ = sender.send(addr.to_string());
                    }
                })
            })
            .context("cannot start a thread")?;
        proc.last_line = Some(
            std::thread::Builder::new()
                .spawn(move || last_line(stdout))
                .context("cannot start a thread")?,
        );
        Ok(proc)
    }

    /// Fails (with the end of its log) when the process has exited.
    pub(super) fn running(&mut self) -> anyhow::Result<()> {
        match self.child.try_wait()? {
            None => Ok(()),
            Some(status) => anyhow::bail!(
                "{} exited ({status}); the end of its log:\n{}",
                self.name,
                self.log_tail()
            ),
        }
    }

    /// User and system CPU seconds the process has used so far.
    pub(super) fn cpu_seconds(&self) -> anyhow::Result<f64> {
        let path = format!("/proc/{}/stat", self.child.id());
        let stat = std::fs::read_to_string(&path).with_context(|| format!("cannot read {path}"))?;
        // Fields after the command name (which may hold spaces): state is field 3,
        // utime and stime are fields 14 and 15.
        let fields: Vec<&str> = stat
            .rsplit_once(") ")
            .map_or("", |(_, rest)| rest)
            .split(' ')
            .collect();
        let ticks = |i: usize| fields.get(i - 3).and_then(|f| f.parse::<f64>().ok());
        match (ticks(14), ticks(15)) {
            (Some(user), Some(system)) => Ok((user + system) / USER_HZ),
            _ => anyhow::bail!("{path} has no utime and stime: {stat:?}"),
        }
    }

    pub(super) fn log_tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(8)..].join("\n")
    }

    /// The address the process serves its metrics on (it prints it at start).
    pub(super) fn metrics_addr(&mut self, bench: &Bench) -> anyhow::Result<String> {
        let deadline = Instant::now() + Duration::from_secs(120);
        loop {
            match self.metrics.recv_timeout(POLL) {
                Ok(addr) => return Ok(addr),
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    bench.check(&mut [&mut *self])?;
                    anyhow::ensure!(
                        Instant::now() < deadline,
                        "{} printed no metrics address within 120 s",
                        self.name
                    );
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    // Its stderr closed: it exited, or never prints one.
                    std::thread::sleep(POLL);
                    self.running()?;
                    anyhow::bail!("{} closed its stderr without a metrics address", self.name);
                }
            }
        }
    }

    /// SIGTERM, then SIGKILL after `grace`; returns the last stdout line, if any.
    pub(super) fn stop(mut self, grace: Duration) -> anyhow::Result<Option<String>> {
        if self.child.try_wait()?.is_none() {
            let _ = Command::new("kill")
                .args(["-TERM", &self.child.id().to_string()])
                .stderr(Stdio::null())
                .status();
            let deadline = Instant::now() + grace;
            while self.child.try_wait()?.is_none() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(50));
            }
            if self.child.try_wait()?.is_none() {
                progress(format_args!(
                    "{} ignored SIGTERM for {grace:?}: killed",
                    self.name
                ));
                self.child.kill()?;
            }
            self.child.wait()?;
        }
        // The reader ends with the pipe; a descendant holding it open is not waited for.
        let reader = self.last_line.take().context("stdout reader")?;
        let deadline = Instant::now() + Duration::from_secs(5);
        while !reader.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        if !reader.is_finished() {
            return Ok(None);
        }
        let line = reader.join().unwrap_or_default();
        Ok((!line.is_empty()).then_some(line))
    }
}
