//! Snapshot files of a [`PrioritizedReplay`]: every stored transition, priority,
//! counter and the RNG state, so a restored replay samples exactly as the original.
//!
//! Layout (little endian): magic `UNLOADRP`, format version u32, body length u64,
//! body, CRC-32 of the body. Written to a temporary file in the same directory,
//! fsynced, then renamed over the target, so a crash leaves the old or the new file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use rand_chacha::ChaCha8Rng;

use crate::config::ReplayParams;
use crate::cow_chunks::CowChunks;
use crate::frame_store::{Frame, FrameStore};
use crate::le_reader::ReadLe;
use crate::prioritized_replay::{Counters, PrioritizedReplay};
use crate::priority_tree::PriorityTree;
use crate::slot::Slot;
use crate::transition::{TransitionError, check_stored};
use crate::{MASK_WORDS, OBS_BYTES, WorkspaceMask};

const MAGIC: &[u8; 8] = b"UNLOADRP";
/// Format version written and the only one read (3: frames of RGB and height).
pub const SNAPSHOT_VERSION: u32 = 3;
const HEADER_BYTES: u64 = 8 + 4 + 8;
const SLOT_BYTES: u64 = 4 + 4 + 8 + MASK_WORDS as u64 * 8 + 4 + 4 + 2 + 2 + 4 + 8 + 8 + 8;

/// Why a snapshot could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The file system refused.
    #[error("snapshot {path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause (in the message, not a `source`, so that it is printed once).
        cause: std::io::Error,
    },
    /// The file does not start with the snapshot magic.
    #[error(
        "{path} is not a replay snapshot (bad magic); point the replay at a snapshot file or remove it"
    )]
    NotASnapshot {
        /// The file.
        path: PathBuf,
    },
    /// Written by another format version.
    #[error(
        "snapshot {path} has format version {found}, this build reads version {expected}; start without it (remove the file) or use the build that wrote it"
    )]
    WrongVersion {
        /// The file.
        path: PathBuf,
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// Shorter than its header says (an interrupted copy?).
    #[error(
        "snapshot {path} is truncated: {actual} bytes, the header says {expected}; remove it or restore a complete copy"
    )]
    Truncated {
        /// The file.
        path: PathBuf,
        /// Bytes the header announces.
        expected: u64,
        /// Bytes present.
        actual: u64,
    },
    /// Checksum mismatch or inconsistent contents.
    #[error("snapshot {path} is corrupt: {reason}; remove it or restore a good copy")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// Intact, but a stored transition fails [`crate::Transition::check`] (written by a
    /// build that did not check): restored, it would stop the learner that samples it.
    #[error(
        "snapshot {path} holds a bad transition in slot {slot}: {error}. A learner cannot train on it: delete the snapshot (the replay starts empty) or restore an older copy"
    )]
    BadTransition {
        /// The file.
        path: PathBuf,
        /// Ring index of the transition.
        slot: usize,
        /// What is wrong with it.
        error: TransitionError,
    },
    /// Valid, but made with parameters that cannot be combined with the config.
    #[error(
        "snapshot {path} was made with {what} = {snapshot}, the config says {config}; use the same value or start without the snapshot"
    )]
    Mismatch {
        /// The file.
        path: PathBuf,
        /// The parameter.
        what: &'static str,
        /// Value in the snapshot.
        snapshot: String,
        /// Value in the config.
        config: String,
    },
}

impl PrioritizedReplay {
    /// Writes the whole replay to `path` crash-safely. Returns the bytes written.
    /// To keep inserting meanwhile, call it on a clone (cheap) from another thread.
    pub fn write_snapshot(&self, path: &Path) -> Result<u64, SnapshotError> {
        let io = |cause| SnapshotError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io)?;
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default();
        let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
        let result = (|| {
            let file = File::create(&tmp)?;
            let mut w = BufWriter::with_capacity(1 << 20, file);
            let body = self.body_len();
            w.write_all(MAGIC)?;
            w.write_all(&SNAPSHOT_VERSION.to_le_bytes())?;
            w.write_all(&body.to_le_bytes())?;
            let mut crc = CrcWriter {
                inner: &mut w,
                hasher: crc32fast::Hasher::new(),
                written: 0,
            };
            self.write_body(&mut crc)?;
            let (sum, written) = (crc.hasher.finalize(), crc.written);
            debug_assert_eq!(written, body);
            w.write_all(&sum.to_le_bytes())?;
            let file = w.into_inner().map_err(|e| e.into_error())?;
            file.sync_all()?;
            drop(file);
            std::fs::rename(&tmp, path)?;
            File::open(dir)?.sync_all()?;
            Ok(HEADER_BYTES + body + 4)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result.map_err(io)
    }

    /// Reads a snapshot written by [`Self::write_snapshot`]. `params` must agree on
    /// capacity and alpha; the rest (beta schedule, seed) is taken from the config,
    /// the RNG state from the file.
    pub fn read_snapshot(path: &Path, params: &ReplayParams) -> Result<Self, SnapshotError> {
        let p = || path.to_path_buf();
        let io = |cause| SnapshotError::Io { path: p(), cause };
        let file = File::open(path).map_err(io)?;
        let actual = file.metadata().map_err(io)?.len();
        let mut r = BufReader::with_capacity(1 << 20, file);
        let mut header = [0u8; HEADER_BYTES as usize];
        if actual < HEADER_BYTES {
            let mut magic = [0u8; 8];
            let n = r.read(&mut magic).map_err(io)?;
            if magic[..n] != MAGIC[..n.min(8)] {
                return Err(SnapshotError::NotASnapshot { path: p() });
            }
            return Err(SnapshotError::Truncated {
                path: p(),
                expected: HEADER_BYTES,
                actual,
            });
        }
        r.read_exact(&mut header).map_err(io)?;
        if &header[..8] != MAGIC {
            return Err(SnapshotError::NotASnapshot { path: p() });
        }
        let mut fields = &header[8..];
        let version = fields.le_u32().map_err(io)?;
        if version != SNAPSHOT_VERSION {
            return Err(SnapshotError::WrongVersion {
                path: p(),
                found: version,
                expected: SNAPSHOT_VERSION,
            });
        }
        let body = fields.le_u64().map_err(io)?;
        let expected = HEADER_BYTES.saturating_add(body).saturating_add(4);
        if actual < expected {
            return Err(SnapshotError::Truncated {
                path: p(),
                expected,
                actual,
            });
        }
        if actual > expected {
            return Err(SnapshotError::Corrupt {
                path: p(),
                reason: format!("{} bytes after the end", actual - expected),
            });
        }
        let mut crc = CrcReader {
            inner: &mut r,
            hasher: crc32fast::Hasher::new(),
            left: body,
        };
        let parsed = read_body(&mut crc, params);
        let left = crc.left;
        // Hash whatever the parser did not read, so the checksum verdict comes first.
        std::io::copy(&mut crc, &mut std::io::sink()).map_err(io)?;
        let sum = crc.hasher.finalize();
        let stored = r.le_u32().map_err(io)?;
        let corrupt = |reason: String| SnapshotError::Corrupt { path: p(), reason };
        if stored != sum {
            return Err(corrupt("checksum mismatch".into()));
        }
        match parsed {
            Err(BodyError::Mismatch {
                what,
                snapshot,
                config,
            }) => Err(SnapshotError::Mismatch {
                path: p(),
                what,
                snapshot,
                config,
            }),
            Err(BodyError::BadTransition { slot, error }) => Err(SnapshotError::BadTransition {
                path: p(),
                slot,
                error,
            }),
            Err(e) => Err(corrupt(e.to_string())),
            Ok(_) if left != 0 => Err(corrupt(format!("{left} unread body bytes"))),
            Ok(replay) => Ok(replay),
        }
    }

    fn body_len(&self) -> u64 {
        let (frames, _, free) = self.frames.parts();
        let params = 8 * 7;
        let counters = 8 * 7 + 8;
        let rng = 32 + 8 + 16;
        let map = 8 + self.last_next_obs.len() as u64 * 8;
        let slots = 8 + self.slots.len() as u64 * SLOT_BYTES;
        let frames = 8 + frames.len() as u64 * (4 + OBS_BYTES as u64) + 8 + free.len() as u64 * 4;
        params + counters + rng + map + slots + frames
    }

    fn write_body(&self, w: &mut impl Write) -> std::io::Result<()> {
        let p = &self.params;
        put_u64(w, p.capacity as u64)?;
        for v in [p.alpha, p.beta_start, p.beta_end] {
            w.write_all(&v.to_le_bytes())?;
        }
        put_u64(w, p.beta_anneal_batches)?;
        w.write_all(&p.priority_epsilon.to_le_bytes())?;
        put_u64(w, p.seed)?;
        let c = &self.counters;
        for v in [
            c.inserts,
            c.batches,
            c.sampled,
            c.updates,
            c.stale_updates,
            c.evictions,
            c.episodes,
            self.cursor as u64,
        ] {
            put_u64(w, v)?;
        }
        w.write_all(&self.rng.get_seed())?;
        put_u64(w, self.rng.get_stream())?;
        w.write_all(&self.rng.get_word_pos().to_le_bytes())?;
        put_u64(w, self.last_next_obs.len() as u64)?;
        for (&actor, &frame) in &self.last_next_obs {
            w.write_all(&actor.to_le_bytes())?;
            w.write_all(&frame.to_le_bytes())?;
        }
        put_u64(w, self.slots.len() as u64)?;
        for (i, s) in self.slots.iter().enumerate() {
            w.write_all(&s.obs.to_le_bytes())?;
            w.write_all(&s.next_obs.to_le_bytes())?;
            put_u64(w, s.generation)?;
            for word in s.next_mask.0 {
                put_u64(w, word)?;
            }
            w.write_all(&s.reward.to_le_bytes())?;
            w.write_all(&s.discount.to_le_bytes())?;
            w.write_all(&s.action.to_le_bytes())?;
            w.write_all(&s.step.to_le_bytes())?;
            w.write_all(&s.actor_id.to_le_bytes())?;
            put_u64(w, s.episode_id)?;
            put_u64(w, s.weight_version)?;
            w.write_all(&self.tree.raw(i).to_le_bytes())?;
        }
        let (frames, refs, free) = self.frames.parts();
        put_u64(w, frames.len() as u64)?;
        for (frame, refs) in frames.iter().zip(refs) {
            w.write_all(&refs.to_le_bytes())?;
            w.write_all(frame)?;
        }
        put_u64(w, free.len() as u64)?;
        for f in free {
            w.write_all(&f.to_le_bytes())?;
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
enum BodyError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Invalid(String),
    #[error("{what} differs")]
    Mismatch {
        what: &'static str,
        snapshot: String,
        config: String,
    },
    #[error("slot {slot}: {error}")]
    BadTransition { slot: usize, error: TransitionError },
}

fn read_body(r: &mut impl Read, config: &ReplayParams) -> Result<PrioritizedReplay, BodyError> {
    let invalid = |m: String| BodyError::Invalid(m);
    let capacity = r.le_u64()? as usize;
    let (alpha, beta_start, beta_end) = (r.le_f64()?, r.le_f64()?, r.le_f64()?);
    let _anneal = r.le_u64()?;
    let priority_epsilon = r.le_f64()?;
    let _seed = r.le_u64()?;
    if capacity != config.capacity {
        return Err(BodyError::Mismatch {
            what: "replay.capacity",
            snapshot: capacity.to_string(),
            config: config.capacity.to_string(),
        });
    }
    if alpha != config.alpha || priority_epsilon != config.priority_epsilon {
        return Err(BodyError::Mismatch {
            what: "replay.alpha / priority_epsilon",
            snapshot: format!("{alpha} / {priority_epsilon}"),
            config: format!("{} / {}", config.alpha, config.priority_epsilon),
        });
    }
    let _ = (beta_start, beta_end);
    let mut c = [0u64; 8];
    for v in &mut c {
        *v = r.le_u64()?;
    }
    let counters = Counters {
        inserts: c[0],
        batches: c[1],
        sampled: c[2],
        updates: c[3],
        stale_updates: c[4],
        evictions: c[5],
        episodes: c[6],
        rejected: 0,
    };
    let cursor = c[7] as usize;
    let seed = r.le_bytes::<32>()?;
    let stream = r.le_u64()?;
    let position = u128::from_le_bytes(r.le_bytes()?);
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos(position);

    let actors = r.le_u64()?;
    if actors > u32::MAX as u64 {
        return Err(invalid(format!("{actors} actors")));
    }
    let mut last_next_obs = BTreeMap::new();
    let mut map_frames = Vec::new();
    for _ in 0..actors {
        let (actor, frame) = (r.le_u32()?, r.le_u32()?);
        last_next_obs.insert(actor, frame);
        map_frames.push(frame);
    }
    let len = r.le_u64()? as usize;
    if len > capacity || cursor >= capacity || (len < capacity && cursor != len) {
        return Err(invalid(format!(
            "{len} transitions, cursor {cursor}, capacity {capacity}"
        )));
    }
    let mut slots = CowChunks::new();
    let mut tree = PriorityTree::new(capacity);
    for i in 0..len {
        let (obs, next_obs, generation) = (r.le_u32()?, r.le_u32()?, r.le_u64()?);
        let mut mask = [0u64; MASK_WORDS];
        for w in &mut mask {
            *w = r.le_u64()?;
        }
        let (reward, discount) = (f32::from_bits(r.le_u32()?), f32::from_bits(r.le_u32()?));
        let (action, step) = (r.le_u16()?, r.le_u16()?);
        let (actor_id, episode_id, weight_version) = (r.le_u32()?, r.le_u64()?, r.le_u64()?);
        let raw = r.le_f64()?;
        if !(raw.is_finite() && raw >= priority_epsilon) {
            return Err(invalid(format!("priority {raw} of slot {i}")));
        }
        check_stored(actor_id, episode_id, step, action, reward, discount)
            .map_err(|error| BodyError::BadTransition { slot: i, error })?;
        tree.set(i, raw.powf(alpha), raw);
        slots.push(Slot {
            obs,
            next_obs,
            generation,
            next_mask: WorkspaceMask(mask),
            reward,
            discount,
            action,
            step,
            actor_id,
            episode_id,
            weight_version,
        });
    }
    let n_frames = r.le_u64()?;
    if n_frames > 2 * capacity as u64 + actors {
        return Err(invalid(format!(
            "{n_frames} frames for capacity {capacity}"
        )));
    }
    let mut frames = CowChunks::new();
    let mut refs = Vec::with_capacity(n_frames as usize);
    let mut frame: Box<Frame> = Box::new([0; OBS_BYTES]);
    for _ in 0..n_frames {
        refs.push(r.le_u32()?);
        r.read_exact(&mut frame[..])?;
        frames.push(*frame);
    }
    let n_free = r.le_u64()?;
    if n_free > n_frames {
        return Err(invalid(format!("{n_free} free of {n_frames} frames")));
    }
    let free = (0..n_free)
        .map(|_| r.le_u32())
        .collect::<Result<Vec<_>, _>>()?;
    // Every reference must point at a frame whose count covers it.
    let mut counted = vec![0u32; n_frames as usize];
    for f in slots
        .iter()
        .flat_map(|s: &Slot| [s.obs, s.next_obs])
        .chain(map_frames)
    {
        let c = counted
            .get_mut(f as usize)
            .ok_or_else(|| invalid(format!("frame {f} of {n_frames}")))?;
        *c += 1;
    }
    if counted != refs {
        return Err(invalid(
            "frame reference counts do not match the transitions".into(),
        ));
    }
    let frames = FrameStore::from_parts(frames, refs, free).map_err(invalid)?;
    let params = ReplayParams {
        capacity,
        alpha,
        priority_epsilon,
        ..config.clone()
    };
    Ok(PrioritizedReplay {
        params,
        tree,
        slots,
        frames,
        last_next_obs,
        cursor,
        counters,
        rng,
        rejections: BTreeMap::new(),
        episode_ends: BTreeMap::new(),
    })
}

struct CrcWriter<'a, W: Write> {
    inner: &'a mut W,
    hasher: crc32fast::Hasher,
    written: u64,
}

impl<W: Write> Write for CrcWriter<'_, W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.written += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Hashes what it reads and refuses to read past the body.
struct CrcReader<'a, R: Read> {
    inner: &'a mut R,
    hasher: crc32fast::Hasher,
    left: u64,
}

impl<R: Read> Read for CrcReader<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let max = buf.len().min(self.left.min(usize::MAX as u64) as usize);
        let n = self.inner.read(&mut buf[..max])?;
        self.hasher.update(&buf[..n]);
        self.left -= n as u64;
        Ok(n)
    }
}

fn put_u64(w: &mut impl Write, v: u64) -> std::io::Result<()> {
    w.write_all(&v.to_le_bytes())
}
