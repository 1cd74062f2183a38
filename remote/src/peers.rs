//! The bridge's table of remote actors: who is connected (id, process token), when
//! each was last heard from, and the channel to its forwarder. A concurrent map: the
//! query handlers of different actors do not wait for each other.

use dashmap::DashMap;
use dashmap::mapref::entry::Entry;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use zenoh::query::Query;

use super::wire::{Hello, Refusal};

/// What a forwarder is asked to do.
pub enum Work {
    /// Answer this hello once connected to the replay.
    Hello(Query),
    /// Forward this chunk query's transitions.
    Chunk(Query),
}

struct Peer {
    token: u64,
    work: mpsc::Sender<Work>,
    last_seen: Instant,
    /// Set while the forwarder handles a message (a chunk held back by the rate
    /// limiter is not silence).
    busy: Arc<AtomicBool>,
}

/// The remote actors a bridge knows.
pub struct Peers {
    peers: DashMap<u32, Peer>,
    /// Ids of the head's local actors (`0..local`): never given to a remote actor.
    local: u32,
    /// Most remote actors at once: the replay's actor slots the local actors leave.
    capacity: usize,
    /// Silence after which a peer is dropped.
    timeout: Duration,
}

/// Why a hello was refused, and the query to answer.
pub type Refused = Box<(Refusal, String, Query)>;

/// A newly admitted peer: its forwarder's inbox and busy flag.
pub struct Admitted {
    /// Where the bridge sends the peer's messages.
    pub work: mpsc::Receiver<Work>,
    /// Set by the forwarder while it works.
    pub busy: Arc<AtomicBool>,
}

impl Peers {
    /// An empty table of at most `capacity` peers; ids below `local` belong to local
    /// actors, silence longer than `timeout` drops a peer.
    pub fn new(local: u32, capacity: usize, timeout: Duration) -> Self {
        Self {
            peers: DashMap::new(),
            local,
            capacity,
            timeout,
        }
    }

    /// Admits `hello`'s actor: `Ok(Some(_))` for a new peer (start its forwarder),
    /// `Ok(None)` for one already connected with this token; the hello goes to the
    /// forwarder either way. Another live process with the same id is refused, and so
    /// is a new id once `capacity` peers are known (checked before the entry is taken:
    /// hellos handled at the same moment may pass it by one each).
    pub fn admit(&self, hello: &Hello, query: Query) -> Result<Option<Admitted>, Refused> {
        let id = hello.actor_id;
        if id < self.local {
            let why = format!(
                "actor id {id} belongs to one of the head's {} local actors (0..{}); pick another --id",
                self.local, self.local
            );
            return Err(Box::new((Refusal::DuplicateId, why, query)));
        }
        if !self.peers.contains_key(&id) && self.peers.len() >= self.capacity {
            let why = format!(
                "the head serves at most {} remote actors (replay.service.max_actors less its {} local ones) and has them; try again later",
                self.capacity, self.local
            );
            return Err(Box::new((Refusal::Full, why, query)));
        }
        // The entry holds its shard's lock: check and replace are one step.
        let entry = self.peers.entry(id);
        if let Entry::Occupied(occupied) = &entry {
            let peer = occupied.get();
            if peer.token == hello.token {
                let _ = peer.work.send(Work::Hello(query));
                if let Entry::Occupied(mut occupied) = entry {
                    occupied.get_mut().last_seen = Instant::now();
                }
                return Ok(None);
            }
            let silent = peer.last_seen.elapsed();
            if silent < self.timeout || peer.busy.load(Ordering::Relaxed) {
                let why = format!(
                    "actor id {id} is taken by a live remote actor (heard from {:.1} s ago); an id frees up after remote.actor_timeout_s = {} s of silence",
                    silent.as_secs_f64(),
                    self.timeout.as_secs()
                );
                return Err(Box::new((Refusal::DuplicateId, why, query)));
            }
            eprintln!(
                "bridge: remote actor {id} came back as a new process; the old one is dropped"
            );
        }
        let (work, inbox) = mpsc::channel();
        let _ = work.send(Work::Hello(query));
        let busy = Arc::new(AtomicBool::new(false));
        entry.insert(Peer {
            token: hello.token,
            work,
            last_seen: Instant::now(),
            busy: busy.clone(),
        });
        Ok(Some(Admitted { work: inbox, busy }))
    }

    /// Hands `query` to the forwarder of `id` if `token` is its process; gives it back
    /// if the bridge does not know that process (it restarted, or dropped it).
    pub fn route(&self, id: u32, token: u64, query: Query) -> Result<(), Box<Query>> {
        match self.peers.get_mut(&id).filter(|p| p.token == token) {
            Some(mut peer) => {
                peer.last_seen = Instant::now();
                peer.work.send(Work::Chunk(query)).map_err(|e| match e.0 {
                    Work::Chunk(q) | Work::Hello(q) => Box::new(q),
                })
            }
            None => Err(Box::new(query)),
        }
    }

    /// Notes that `id`'s forwarder just answered.
    pub fn touch(&self, id: u32, token: u64) {
        if let Some(mut peer) = self.peers.get_mut(&id).filter(|p| p.token == token) {
            peer.last_seen = Instant::now();
        }
    }

    /// Forgets `id` if `token` is still its process.
    pub fn remove(&self, id: u32, token: u64) {
        self.peers.remove_if(&id, |_, p| p.token == token);
    }

    /// Drops every peer silent for longer than the timeout; returns them with their
    /// silence.
    pub fn drop_silent(&self) -> Vec<(u32, Duration)> {
        let mut silent = Vec::new();
        self.peers.retain(|id, p| {
            let quiet = p.last_seen.elapsed();
            let keep = p.busy.load(Ordering::Relaxed) || quiet <= self.timeout;
            if !keep {
                silent.push((*id, quiet));
            }
            keep
        });
        silent
    }

    /// Peers connected now.
    pub fn count(&self) -> usize {
        self.peers.len()
    }

    /// Forgets every peer (their forwarders stop).
    pub fn clear(&self) {
        self.peers.clear();
    }
}
