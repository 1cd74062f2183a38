//! A growable array stored in fixed-size chunks behind `Arc`s, so that a clone (for a
//! snapshot being written in the background) costs one pointer per chunk and a write
//! copies only the chunk it touches while that snapshot still shares it.

use std::sync::Arc;

/// Elements per chunk.
const CHUNK: usize = 256;

/// Chunked, copy-on-write array of `T`.
#[derive(Clone, Debug)]
pub struct CowChunks<T: Clone> {
    chunks: Vec<Arc<Vec<T>>>,
    len: usize,
}

impl<T: Clone> Default for CowChunks<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Clone> CowChunks<T> {
    /// An empty array.
    pub fn new() -> Self {
        Self {
            chunks: Vec::new(),
            len: 0,
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there is no element.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Appends `value` and returns its index.
    pub fn push(&mut self, value: T) -> usize {
        if self.len.is_multiple_of(CHUNK) {
            self.chunks.push(Arc::new(Vec::with_capacity(CHUNK)));
        }
        let chunk = self.chunks.last_mut().expect("a chunk was just ensured");
        Arc::make_mut(chunk).push(value);
        self.len += 1;
        self.len - 1
    }

    /// Element `index` (panics past the end, like a slice).
    pub fn get(&self, index: usize) -> &T {
        assert!(index < self.len, "index {index} out of {}", self.len);
        &self.chunks[index / CHUNK][index % CHUNK]
    }

    /// Element `index` for writing; copies its chunk first if a clone shares it.
    pub fn get_mut(&mut self, index: usize) -> &mut T {
        assert!(index < self.len, "index {index} out of {}", self.len);
        &mut Arc::make_mut(&mut self.chunks[index / CHUNK])[index % CHUNK]
    }

    /// All elements in order.
    pub fn iter(&self) -> impl Iterator<Item = &T> {
        self.chunks.iter().flat_map(|c| c.iter())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clone_is_isolated_from_later_writes() {
        let mut a = CowChunks::new();
        for i in 0..1000u32 {
            a.push(i);
        }
        let b = a.clone();
        *a.get_mut(700) = 7;
        a.push(1000);
        assert_eq!(*b.get(700), 700);
        assert_eq!(b.len(), 1000);
        assert_eq!(*a.get(700), 7);
        assert_eq!(a.iter().count(), 1001);
    }
}
