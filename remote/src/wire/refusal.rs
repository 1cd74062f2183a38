//! Why the head refused a message: a [`Refusal`] code in the first byte of its error
//! reply, then a text. A message that does not decode gives a [`DecodeError`]; each of
//! its variants is one refusal.

use std::fmt;

/// Why the bridge refused a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Refusal {
    /// The sender's config fingerprint differs from the head's (fatal for the sender).
    ConfigMismatch = 1,
    /// Another live remote actor has this id (retry after the head's actor timeout).
    DuplicateId = 2,
    /// The message could not be parsed or holds invalid values.
    Malformed = 3,
    /// The bridge does not know this actor (it restarted or dropped it): say hello again.
    UnknownActor = 4,
    /// The bridge could not reach the replay service.
    ReplayUnavailable = 5,
    /// Another live remote learner is connected (one at a time).
    LearnerTaken = 6,
    /// A chunk came after a gap (a chunk before it was lost on the way): say hello
    /// again and resend from the first chunk not answered.
    OutOfOrder = 7,
    /// The sender speaks another wire version: another build (fatal for the sender).
    VersionMismatch = 8,
    /// The head serves as many remote actors as its replay has room for (retry later).
    Full = 9,
    /// The sender asked for what its certificate does not allow (e.g. to send as
    /// another actor's id).
    Forbidden = 10,
}

impl Refusal {
    const ALL: [Self; 10] = [
        Self::ConfigMismatch,
        Self::DuplicateId,
        Self::Malformed,
        Self::UnknownActor,
        Self::ReplayUnavailable,
        Self::LearnerTaken,
        Self::OutOfOrder,
        Self::VersionMismatch,
        Self::Full,
        Self::Forbidden,
    ];

    /// The `reason` label of `bridge_refused_total`.
    pub fn label(self) -> &'static str {
        match self {
            Self::ConfigMismatch => "config_mismatch",
            Self::DuplicateId => "duplicate_id",
            Self::Malformed => "malformed",
            Self::UnknownActor => "unknown_actor",
            Self::ReplayUnavailable => "replay_unavailable",
            Self::LearnerTaken => "learner_taken",
            Self::OutOfOrder => "out_of_order",
            Self::VersionMismatch => "version_mismatch",
            Self::Full => "full",
            Self::Forbidden => "forbidden",
        }
    }

    /// Whether the sender cannot mend it by trying again (another build or run).
    pub fn is_fatal(self) -> bool {
        matches!(self, Self::ConfigMismatch | Self::VersionMismatch)
    }

    /// Error reply bytes: this code, then `why`.
    pub fn reply(self, why: &str) -> Vec<u8> {
        let mut out = vec![self as u8];
        out.extend_from_slice(why.as_bytes());
        out
    }

    /// Parses an error reply into its refusal and text; an error that starts with no
    /// refusal code (one of Zenoh's own, such as "Timeout") is `None` with all its text.
    pub fn parse(bytes: &[u8]) -> (Option<Self>, String) {
        let code = bytes.first().copied().unwrap_or(0);
        match Self::ALL.into_iter().find(|r| *r as u8 == code) {
            Some(refusal) => (
                Some(refusal),
                String::from_utf8_lossy(&bytes[1..]).into_owned(),
            ),
            None => (None, String::from_utf8_lossy(bytes).into_owned()),
        }
    }
}

/// Why a received message was not taken.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Not a valid message: truncated, trailing bytes, a bad value (the text says
    /// which). [`Refusal::Malformed`].
    Malformed(String),
    /// A message of another run or build: its config fingerprint is not the
    /// receiver's. [`Refusal::ConfigMismatch`].
    ConfigMismatch {
        /// The sender's fingerprint.
        theirs: u64,
        /// The receiver's.
        ours: u64,
    },
    /// A message of another build's wire format. [`Refusal::VersionMismatch`].
    VersionMismatch {
        /// The sender's wire version.
        theirs: u16,
        /// The receiver's.
        ours: u16,
    },
}

impl DecodeError {
    /// The refusal its sender gets.
    pub fn refusal(&self) -> Refusal {
        match self {
            Self::Malformed(_) => Refusal::Malformed,
            Self::ConfigMismatch { .. } => Refusal::ConfigMismatch,
            Self::VersionMismatch { .. } => Refusal::VersionMismatch,
        }
    }
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Malformed(why) => f.write_str(why),
            // The receiver's own fingerprint is not told.
            Self::ConfigMismatch { theirs, .. } => write!(
                f,
                "config fingerprint {theirs:016x} is not the head's (the whole run config and the transport layout); a remote role takes its config from the head, so this is another build or another run"
            ),
            Self::VersionMismatch { theirs, ours } => write!(
                f,
                "wire version {theirs}, this build speaks {ours}: run one build on the head and every remote role"
            ),
        }
    }
}

impl std::error::Error for DecodeError {}

/// A short read, trailing bytes or a value the shared reader or a payload decoder
/// rejected.
impl From<anyhow::Error> for DecodeError {
    fn from(error: anyhow::Error) -> Self {
        Self::Malformed(format!("{error:#}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_refusal_parses_back_and_labels_differ() {
        let mut labels = std::collections::HashSet::new();
        for refusal in Refusal::ALL {
            assert_eq!(
                Refusal::parse(&refusal.reply("why")),
                (Some(refusal), "why".to_string())
            );
            assert!(labels.insert(refusal.label()));
        }
        // ALL holds every code from 1 up.
        for code in 1..=Refusal::ALL.len() as u8 {
            assert!(Refusal::parse(&[code]).0.is_some(), "code {code}");
        }
        for code in [0, Refusal::ALL.len() as u8 + 1] {
            assert_eq!(Refusal::parse(&[code, b'x']).0, None);
        }
        // Zenoh's own errors keep their whole text.
        assert_eq!(Refusal::parse(b"Timeout"), (None, "Timeout".to_string()));
        let mismatch = DecodeError::ConfigMismatch {
            theirs: 1,
            ours: 0xabcdef,
        };
        assert!(!mismatch.to_string().contains("abcdef"), "{mismatch}");
        assert_eq!(Refusal::parse(&[]).0, None);
        for (error, refusal) in [
            (DecodeError::Malformed("x".into()), Refusal::Malformed),
            (
                DecodeError::ConfigMismatch { theirs: 1, ours: 2 },
                Refusal::ConfigMismatch,
            ),
            (
                DecodeError::VersionMismatch { theirs: 2, ours: 1 },
                Refusal::VersionMismatch,
            ),
        ] {
            assert_eq!(error.refusal(), refusal);
            assert_eq!(refusal.is_fatal(), refusal != Refusal::Malformed);
        }
    }
}
