//! The newest acting weights, learner -> actors, as one versioned shared-memory
//! payload of bytes on the run's `weights` topic (the format is the networks'; this end
//! only moves and checks it). Lossy with a history of one ([`LatestTopic`]): a slow or
//! dead actor never blocks the learner, and an actor that joins late gets the newest
//! version at once.

use std::mem::MaybeUninit;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::ZeroCopySend;
use unload_replay::ServiceConfig;
use unload_replay::transport::ipc::{LatestTopic, Svc};

/// The topic under the replay's `service.name`.
const TOPIC: &str = "weights";

/// Header of a weights payload.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct WeightsHeader {
    /// Version of the weights (learner updates when exported).
    pub version: u64,
    /// CRC-32 of the payload bytes.
    pub checksum: u64,
}

/// The learner's end.
pub struct IpcWeightsPublisher {
    topic: LatestTopic<WeightsHeader>,
    /// Created at the first publish, sized for that payload (the network's size is
    /// fixed for a run).
    publisher: Option<Publisher<Svc, [u8], WeightsHeader>>,
}

impl IpcWeightsPublisher {
    /// Opens the weights topic of the replay named in `config`.
    pub fn open(config: &ServiceConfig) -> anyhow::Result<Self> {
        Ok(Self {
            topic: LatestTopic::open(config, TOPIC)?,
            publisher: None,
        })
    }

    /// Makes `bytes` (version `version`) the newest weights.
    pub fn publish(&mut self, version: u64, bytes: &[u8]) -> anyhow::Result<()> {
        // SAFETY: the closure initialises all of `out`, which is `bytes.len()` long
        // (`MaybeUninit<u8>` has the layout of `u8`).
        unsafe {
            self.publish_with(version, bytes.len(), |out| {
                std::ptr::copy_nonoverlapping(bytes.as_ptr(), out.as_mut_ptr().cast(), bytes.len());
                crc32fast::hash(bytes)
            })
        }
    }

    /// Makes the `len` bytes that `write` puts straight into shared memory (version
    /// `version`) the newest weights. `write` returns their CRC32 (`crc32fast`),
    /// computed as it writes, so the payload is not read again; a wrong one makes every
    /// subscriber refuse the version.
    ///
    /// # Safety
    /// `write` must initialise all of the slice it is given (unless it panics): the
    /// bytes are then sent as they are.
    pub unsafe fn publish_with(
        &mut self,
        version: u64,
        len: usize,
        write: impl FnOnce(&mut [MaybeUninit<u8>]) -> u32,
    ) -> anyhow::Result<()> {
        if self.publisher.is_none() {
            self.publisher = Some(self.topic.publisher(len)?);
        }
        let publisher = self.publisher.as_ref().expect("created above");
        let mut sample = publisher
            .loan_slice_uninit(len)
            .map_err(|e| anyhow::anyhow!("cannot loan {len} bytes for weights: {e:?}"))?;
        let checksum = u64::from(write(sample.payload_mut()));
        // SAFETY: `write` initialised the payload (the caller's promise).
        let mut sample = unsafe { sample.assume_init() };
        *sample.user_header_mut() = WeightsHeader { version, checksum };
        sample
            .send()
            .map_err(|e| anyhow::anyhow!("cannot send weights: {e:?}"))?;
        Ok(())
    }

    /// Hands the newest weights to subscribers that joined since the last publish.
    pub fn serve_late_joiners(&self) {
        if let Some(publisher) = &self.publisher {
            let _ = publisher.update_connections();
        }
    }
}

/// An actor's (or evaluator's) end.
pub struct IpcWeightsSubscriber {
    _topic: LatestTopic<WeightsHeader>,
    subscriber: Subscriber<Svc, [u8], WeightsHeader>,
}

impl IpcWeightsSubscriber {
    /// Subscribes to the weights topic of the replay named in `config`.
    pub fn open(config: &ServiceConfig) -> anyhow::Result<Self> {
        let topic = LatestTopic::open(config, TOPIC)?;
        let subscriber = topic.subscriber()?;
        Ok(Self {
            _topic: topic,
            subscriber,
        })
    }

    /// Calls `read(version, bytes)` on the newest weights received since the last call
    /// whose version differs from `have`, straight from shared memory. A payload whose
    /// checksum does not match is an error (the caller keeps what it has).
    pub fn newest<T>(
        &self,
        have: u64,
        read: impl FnOnce(u64, &[u8]) -> anyhow::Result<T>,
    ) -> anyhow::Result<Option<T>> {
        self.newest_unverified(have, |version, bytes, checksum| {
            let found = crc32fast::hash(bytes);
            anyhow::ensure!(
                found == checksum,
                "weights version {version} arrived corrupt ({} bytes, checksum {found:08x} instead of {checksum:08x})",
                bytes.len()
            );
            read(version, bytes)
        })
    }

    /// [`IpcWeightsSubscriber::newest`] for a reader that checks the payload against
    /// its CRC32 `checksum` itself (as it copies it, say): `read(version, bytes,
    /// checksum)` must fail on a mismatch, and keep nothing it read.
    pub fn newest_unverified<T>(
        &self,
        have: u64,
        read: impl FnOnce(u64, &[u8], u32) -> anyhow::Result<T>,
    ) -> anyhow::Result<Option<T>> {
        let mut newest = None;
        while let Some(sample) = self
            .subscriber
            .receive()
            .map_err(|e| anyhow::anyhow!("weights receive failed: {e:?}"))?
        {
            newest = Some(sample);
        }
        let Some(sample) = newest else {
            return Ok(None);
        };
        let header = *sample.user_header();
        if header.version == have {
            return Ok(None);
        }
        // A checksum wider than a CRC32 matches no payload.
        let checksum = u32::try_from(header.checksum).map_err(|_| {
            anyhow::anyhow!(
                "weights version {} carries checksum {:#x}, which is no CRC32",
                header.version,
                header.checksum
            )
        })?;
        read(header.version, sample.payload(), checksum).map(Some)
    }
}
