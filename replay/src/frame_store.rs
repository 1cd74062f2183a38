//! Reference-counted storage of observation frames. A transition's s' is usually the
//! next transition's s (same actor, next decision); storing it once halves the memory
//! while sampling stays a plain lookup of two frame indices.

use crate::OBS_BYTES;
use crate::cow_chunks::CowChunks;

/// One stored frame (RGB and height, [`OBS_BYTES`]).
pub type Frame = [u8; OBS_BYTES];

/// Frames with reference counts and a free list of reusable indices.
#[derive(Clone, Debug, Default)]
pub struct FrameStore {
    frames: CowChunks<Frame>,
    refs: Vec<u32>,
    free: Vec<u32>,
}

impl FrameStore {
    /// Stores `frame` with one reference and returns its index.
    pub fn insert(&mut self, frame: &Frame) -> u32 {
        if let Some(index) = self.free.pop() {
            *self.frames.get_mut(index as usize) = *frame;
            self.refs[index as usize] = 1;
            index
        } else {
            self.refs.push(1);
            self.frames.push(*frame) as u32
        }
    }

    /// Adds a reference to a live frame.
    pub fn retain(&mut self, index: u32) {
        debug_assert!(self.refs[index as usize] > 0, "retain of a freed frame");
        self.refs[index as usize] += 1;
    }

    /// Drops a reference; the frame's index is reused once none is left.
    pub fn release(&mut self, index: u32) {
        let refs = &mut self.refs[index as usize];
        debug_assert!(*refs > 0, "release of a freed frame");
        *refs -= 1;
        if *refs == 0 {
            self.free.push(index);
        }
    }

    /// The frame at `index`.
    pub fn get(&self, index: u32) -> &Frame {
        self.frames.get(index as usize)
    }

    /// Frames allocated (live or free).
    pub fn allocated(&self) -> usize {
        self.frames.len()
    }

    /// Frames that some transition (or an actor's pending s') still references.
    pub fn live(&self) -> usize {
        self.frames.len() - self.free.len()
    }

    /// Parts for a snapshot: frames, reference counts, free list.
    pub(crate) fn parts(&self) -> (&CowChunks<Frame>, &[u32], &[u32]) {
        (&self.frames, &self.refs, &self.free)
    }

    /// Rebuilds from snapshot parts; checks that counts and free list agree.
    pub(crate) fn from_parts(
        frames: CowChunks<Frame>,
        refs: Vec<u32>,
        free: Vec<u32>,
    ) -> Result<Self, String> {
        if refs.len() != frames.len() {
            return Err(format!(
                "{} reference counts for {} frames",
                refs.len(),
                frames.len()
            ));
        }
        let zero = refs.iter().filter(|r| **r == 0).count();
        let mut seen = vec![false; refs.len()];
        let free_ok = free.iter().all(|&i| {
            let fresh = refs.get(i as usize) == Some(&0) && !seen[i as usize];
            if fresh {
                seen[i as usize] = true;
            }
            fresh
        });
        if zero != free.len() || !free_ok {
            return Err("frame free list does not match the reference counts".into());
        }
        Ok(Self { frames, refs, free })
    }
}
