//! The envelope every message of both protocols shares: the 16-byte header (magic,
//! wire version, kind, the sender's config fingerprint) and the readers of the fields
//! both protocols use.

use unload_replay::LeReader;

use super::refusal::DecodeError;

/// First bytes of every message.
const MAGIC: [u8; 4] = *b"UNLZ";
/// Wire format version; a peer with another is refused (2: frames of RGB and height).
pub const WIRE_VERSION: u16 = 2;
/// Bytes of the header.
pub(super) const HEADER_BYTES: usize = 16;

/// What a message is: the header's kind field.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u16)]
pub(super) enum Kind {
    /// [`ActorMessage::Hello`](super::ActorMessage::Hello).
    Hello = 1,
    /// [`ActorMessage::Chunk`](super::ActorMessage::Chunk).
    Chunk = 2,
    /// [`ActorMessage::WeightsRequest`](super::ActorMessage::WeightsRequest).
    Weights = 3,
    /// [`LearnerMessage::Sample`](super::LearnerMessage::Sample).
    Sample = 4,
    /// [`LearnerMessage::Priorities`](super::LearnerMessage::Priorities).
    Priorities = 5,
    /// [`LearnerMessage::Publish`](super::LearnerMessage::Publish).
    Publish = 6,
}

impl Kind {
    pub(super) const ALL: [Self; 6] = [
        Self::Hello,
        Self::Chunk,
        Self::Weights,
        Self::Sample,
        Self::Priorities,
        Self::Publish,
    ];
}

/// A new message of `kind` from a sender whose config fingerprint is `fingerprint`,
/// with room for `body` more bytes.
pub(super) fn start(kind: Kind, fingerprint: u64, body: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + body);
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    out.extend_from_slice(&(kind as u16).to_le_bytes());
    out.extend_from_slice(&fingerprint.to_le_bytes());
    out
}

/// Reads the header of `bytes`: its kind and a reader at the body. A sender of
/// another build or config is told so before its body is looked at.
pub(super) fn open(bytes: &[u8], fingerprint: u64) -> Result<(Kind, LeReader<'_>), DecodeError> {
    let mut r = LeReader::new(bytes);
    if r.take(4)? != MAGIC {
        return Err(DecodeError::Malformed(
            "not an unload message (bad magic)".into(),
        ));
    }
    let version = r.u16()?;
    if version != WIRE_VERSION {
        return Err(DecodeError::VersionMismatch {
            theirs: version,
            ours: WIRE_VERSION,
        });
    }
    let code = r.u16()?;
    let kind = Kind::ALL
        .into_iter()
        .find(|k| *k as u16 == code)
        .ok_or_else(|| DecodeError::Malformed(format!("message kind {code} does not exist")))?;
    let theirs = r.u64()?;
    if theirs != fingerprint {
        return Err(DecodeError::ConfigMismatch {
            theirs,
            ours: fingerprint,
        });
    }
    Ok((kind, r))
}

/// Reads a 0/1 flag called `what`.
pub(super) fn flag(r: &mut LeReader<'_>, what: &str) -> Result<bool, DecodeError> {
    match r.u8()? {
        0 => Ok(false),
        1 => Ok(true),
        other => Err(DecodeError::Malformed(format!(
            "{what} {other}, expected 0 or 1"
        ))),
    }
}

/// Decompresses an lz4 block that must unpack to at most `limit` bytes.
pub(super) fn lz4_unpack(body: &[u8], limit: usize) -> Result<Vec<u8>, DecodeError> {
    if body.len() > limit {
        return Err(DecodeError::Malformed(format!(
            "{} compressed bytes for at most {limit} unpacked",
            body.len()
        )));
    }
    // No lz4 block expands more than 255-fold: a short message cannot make the
    // receiver allocate the largest body.
    let mut out = vec![0u8; limit.min(body.len().saturating_mul(255))];
    let n = lz4_flex::block::decompress_into(body, &mut out)
        .map_err(|e| DecodeError::Malformed(format!("lz4: {e}")))?;
    out.truncate(n);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_header_names_what_is_wrong() {
        let good = start(Kind::Hello, 7, 0);
        assert_eq!(open(&good, 7).unwrap().0, Kind::Hello);
        assert_eq!(
            open(&good, 8).unwrap_err(),
            DecodeError::ConfigMismatch { theirs: 7, ours: 8 }
        );
        let mut other_build = good.clone();
        other_build[4] = 9;
        assert_eq!(
            open(&other_build, 7).unwrap_err(),
            DecodeError::VersionMismatch {
                theirs: 9,
                ours: WIRE_VERSION
            }
        );
        // Kind::ALL holds every kind from 1 up.
        for code in 1..=Kind::ALL.len() as u16 {
            let mut message = good.clone();
            message[6..8].copy_from_slice(&code.to_le_bytes());
            assert_eq!(open(&message, 7).unwrap().0 as u16, code);
        }
        let mut no_kind = good.clone();
        no_kind[6] = Kind::ALL.len() as u8 + 1;
        assert_eq!(
            open(&no_kind, 7).unwrap_err().refusal(),
            super::super::refusal::Refusal::Malformed
        );
        for cut in 0..good.len() {
            assert!(open(&good[..cut], 7).is_err(), "cut at {cut}");
        }
    }
}
