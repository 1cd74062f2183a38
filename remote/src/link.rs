//! A remote role's connection to the head: one Zenoh client session, and requests
//! that come back as an answer, a refusal (with the head's reason) or silence.

use std::time::{Duration, Instant};

use zenoh::bytes::ZBytes;
use zenoh::handlers::FifoChannelHandler;
use zenoh::query::Reply;
use zenoh::{Session, Wait};

use super::wire::Refusal;
use unload_launcher::zenoh_link::{CertRole, ZenohLink};
use unload_replay::Shutdown;

/// What came back from one request.
pub enum Answer {
    /// The head's answer.
    Ok(Vec<u8>),
    /// The head refused the request: why (`None`: an unknown code) and its text.
    Refused(Option<Refusal>, String),
    /// No answer within the timeout, or no head at all.
    Silent,
}

/// A session to the head.
pub struct HeadLink {
    session: Session,
    /// The endpoint, for messages.
    pub endpoint: String,
}

impl HeadLink {
    /// Connects to the head on `link` as `role`, waiting up to `wait`.
    pub fn connect(link: &ZenohLink, role: CertRole, wait: Duration) -> anyhow::Result<Self> {
        Ok(Self {
            session: super::connect(link, role, wait)?,
            endpoint: link.endpoint.clone(),
        })
    }

    /// Sends `payload` to the head's `service` and waits up to `timeout` for the answer.
    pub fn request(&self, service: &str, payload: ZBytes, timeout: Duration) -> Answer {
        self.ask(service, payload, timeout).answer()
    }

    /// Sends `payload` to the head's `service` without waiting; the answer (within
    /// `timeout`) comes with [`Pending::answer`].
    pub fn ask(&self, service: &str, payload: ZBytes, timeout: Duration) -> Pending {
        Pending(
            self.session
                .get(super::key(service))
                .payload(payload)
                .timeout(timeout)
                .wait()
                .ok(),
        )
    }

    /// The run's config file, as the head serves it (waits up to `wait`).
    pub fn fetch_config(&self, wait: Duration, shutdown: &Shutdown) -> anyhow::Result<String> {
        let mut backoff = Backoff::new(wait);
        loop {
            let asked = self.ask("config", ZBytes::default(), Duration::from_secs(5));
            match asked.answer_unless(shutdown) {
                Answer::Ok(bytes) => {
                    return String::from_utf8(bytes)
                        .map_err(|_| anyhow::anyhow!("the head's config is not UTF-8"));
                }
                Answer::Refused(_, why) => {
                    anyhow::bail!("the head refused to send its config: {why}")
                }
                Answer::Silent => {
                    let why = format!("no bridge answers at {}", self.endpoint);
                    eprintln!("{why}; retrying");
                    backoff.wait(shutdown, &why)?
                }
            }
        }
    }
}

/// A request on its way (`None` inside: it could not be sent).
pub struct Pending(Option<FifoChannelHandler<Reply>>);

impl Pending {
    /// Waits for the answer (at most the request's timeout).
    pub fn answer(self) -> Answer {
        self.answer_by(None)
    }

    /// [`Pending::answer`], silent after `deadline` at the latest.
    pub fn answer_by(self, deadline: Option<Instant>) -> Answer {
        let Some(replies) = self.0 else {
            return Answer::Silent;
        };
        let reply = match deadline {
            None => replies.recv().ok(),
            Some(deadline) => replies.recv_deadline(deadline).ok().flatten(),
        };
        reply.map_or(Answer::Silent, read)
    }

    /// [`Pending::answer`], silent as soon as `shutdown` is requested (a head whose
    /// rate limiter holds the chunk back does not keep a stopping actor).
    pub fn answer_unless(self, shutdown: &Shutdown) -> Answer {
        let Some(replies) = self.0 else {
            return Answer::Silent;
        };
        while !shutdown.requested() {
            match replies.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(reply)) => return read(reply),
                Ok(None) => {}
                Err(_) => break,
            }
        }
        Answer::Silent
    }
}

/// What one reply says.
fn read(reply: Reply) -> Answer {
    match reply.into_result() {
        Ok(sample) => Answer::Ok(sample.payload().to_bytes().into_owned()),
        Err(error) => match Refusal::parse(&error.payload().to_bytes()) {
            // Zenoh's own reply when no answer came in time.
            (None, text) if text == "Timeout" => Answer::Silent,
            (refusal, text) => Answer::Refused(refusal, text),
        },
    }
}

/// Retry pacing: 0.25 s doubling to 5 s, until a deadline.
pub struct Backoff {
    delay: Duration,
    deadline: Instant,
    limit: Duration,
}

impl Backoff {
    /// Retries for at most `limit` from now.
    pub fn new(limit: Duration) -> Self {
        Self {
            delay: Duration::from_millis(250),
            deadline: Instant::now() + limit,
            limit,
        }
    }

    /// Sleeps before the next try; fails (saying `why`) past the deadline or on shutdown.
    pub fn wait(&mut self, shutdown: &Shutdown, why: &str) -> anyhow::Result<()> {
        anyhow::ensure!(!shutdown.requested(), "stopped while retrying: {why}");
        anyhow::ensure!(
            Instant::now() < self.deadline,
            "gave up after {:?}: {why}",
            self.limit
        );
        std::thread::sleep(
            self.delay
                .min(self.deadline.saturating_duration_since(Instant::now())),
        );
        self.delay = (self.delay * 2).min(Duration::from_secs(5));
        Ok(())
    }
}
