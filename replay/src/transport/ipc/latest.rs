//! A channel of a run's own in the replay's iceoryx2 namespace, beside the replay's
//! services: the newest payload of bytes on one topic, lossy with a history of one, so a
//! slow or dead subscriber never blocks the publisher and a late one gets the newest at
//! once. The learner's weights travel on one (`unload-launcher`'s `weights_ipc`).

use std::fmt::Debug;

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSub;

use super::Svc;
use super::services::{Limits, SPARE, open_node, open_topic};
use crate::config::ServiceConfig;

/// One end's node and the topic, for a user header `H`.
pub struct LatestTopic<H: Debug + ZeroCopySend + 'static> {
    _node: Node<Svc>,
    topic: PubSub<Svc, [u8], H>,
    name: String,
}

impl<H: Debug + ZeroCopySend + 'static> LatestTopic<H> {
    /// Opens (or creates) `service.name/topic` of `config`, with room for a publisher and
    /// a subscriber per actor.
    pub fn open(config: &ServiceConfig, topic: &str) -> anyhow::Result<Self> {
        let node = open_node(config)?;
        let limits = Limits {
            safe_overflow: true,
            history: 1,
            ..Limits::lossless(SPARE, config.max_actors + SPARE, 1)
        };
        let service = open_topic::<[u8], H>(&node, config, topic, limits, |b| b.open_or_create())?;
        Ok(Self {
            _node: node,
            topic: service,
            name: format!("{}/{topic}", config.name),
        })
    }

    /// The publisher, for payloads of `len` bytes at first, with one loan at a time.
    pub fn publisher(&self, len: usize) -> anyhow::Result<Publisher<Svc, [u8], H>> {
        self.topic
            .publisher_builder()
            .initial_max_slice_len(len)
            .max_loaned_samples(1)
            .create()
            .map_err(|e| {
                anyhow::anyhow!(
                    "cannot publish to {}: {e:?} (another publisher there?)",
                    self.name
                )
            })
    }

    /// A subscriber that keeps the newest payload only.
    pub fn subscriber(&self) -> anyhow::Result<Subscriber<Svc, [u8], H>> {
        self.topic
            .subscriber_builder()
            .buffer_size(1)
            .create()
            .map_err(|e| {
                anyhow::anyhow!(
                    "cannot subscribe to {}: {e:?} (more than service.max_actors actors?)",
                    self.name
                )
            })
    }
}
