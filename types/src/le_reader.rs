//! Little-endian numbers from received bytes ([`LeReader`], a cursor over a message)
//! or from a stream too large to hold ([`ReadLe`], a snapshot file): every read checks
//! the length, so a short or hostile input is an error, never a panic.

use std::io::Read;

use anyhow::{bail, ensure};

/// Reads `bytes` front to back.
#[derive(Debug)]
pub struct LeReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> LeReader<'a> {
    /// Starts reading `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    /// Bytes read so far.
    pub fn position(&self) -> usize {
        self.at
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> anyhow::Result<&'a [u8]> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            bail!(
                "truncated: {n} bytes wanted at byte {} of {}",
                self.at,
                self.bytes.len()
            )
        };
        let slice = &self.bytes[self.at..end];
        self.at = end;
        Ok(slice)
    }

    /// The next `N` bytes, as an array.
    pub fn array<const N: usize>(&mut self) -> anyhow::Result<[u8; N]> {
        Ok(self.take(N)?.try_into().expect("take returns N bytes"))
    }

    /// A u8.
    pub fn u8(&mut self) -> anyhow::Result<u8> {
        Ok(self.array::<1>()?[0])
    }

    /// A little-endian u16.
    pub fn u16(&mut self) -> anyhow::Result<u16> {
        Ok(u16::from_le_bytes(self.array()?))
    }

    /// A little-endian u32.
    pub fn u32(&mut self) -> anyhow::Result<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    /// A little-endian u64.
    pub fn u64(&mut self) -> anyhow::Result<u64> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    /// A little-endian f32.
    pub fn f32(&mut self) -> anyhow::Result<f32> {
        Ok(f32::from_le_bytes(self.array()?))
    }

    /// What is left.
    pub fn rest(&mut self) -> &'a [u8] {
        let rest = &self.bytes[self.at..];
        self.at = self.bytes.len();
        rest
    }

    /// Fails unless everything was read.
    pub fn finish(&self) -> anyhow::Result<()> {
        ensure!(
            self.at == self.bytes.len(),
            "{} trailing bytes",
            self.bytes.len() - self.at
        );
        Ok(())
    }
}

/// Little-endian numbers read from a stream; a short stream is an
/// [`std::io::ErrorKind::UnexpectedEof`] error.
pub trait ReadLe: Read {
    /// The next `N` bytes.
    fn le_bytes<const N: usize>(&mut self) -> std::io::Result<[u8; N]> {
        let mut bytes = [0u8; N];
        self.read_exact(&mut bytes)?;
        Ok(bytes)
    }

    /// A little-endian u16.
    fn le_u16(&mut self) -> std::io::Result<u16> {
        self.le_bytes().map(u16::from_le_bytes)
    }

    /// A little-endian u32.
    fn le_u32(&mut self) -> std::io::Result<u32> {
        self.le_bytes().map(u32::from_le_bytes)
    }

    /// A little-endian u64.
    fn le_u64(&mut self) -> std::io::Result<u64> {
        self.le_bytes().map(u64::from_le_bytes)
    }

    /// A little-endian f64.
    fn le_f64(&mut self) -> std::io::Result<f64> {
        self.le_bytes().map(f64::from_le_bytes)
    }
}

impl<R: Read + ?Sized> ReadLe for R {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_little_endian_and_refuses_what_is_not_there() {
        let bytes = [1, 0, 2, 0, 0, 0, 9];
        let mut r = LeReader::new(&bytes);
        assert_eq!(r.u16().unwrap(), 1);
        assert_eq!(r.u32().unwrap(), 2);
        assert!(r.finish().unwrap_err().to_string().contains("1 trailing"));
        assert!(
            r.u16()
                .unwrap_err()
                .to_string()
                .contains("2 bytes wanted at byte 6 of 7")
        );
        assert_eq!(r.rest(), [9]);
        r.finish().unwrap();
    }

    #[test]
    fn a_stream_reads_little_endian_and_a_short_one_is_an_eof_error() {
        let bytes = [1, 0, 2, 0, 0, 0, 9];
        let mut r = &bytes[..];
        assert_eq!(r.le_u16().unwrap(), 1);
        assert_eq!(r.le_u32().unwrap(), 2);
        let error = r.le_u16().unwrap_err();
        assert_eq!(error.kind(), std::io::ErrorKind::UnexpectedEof);
    }
}
