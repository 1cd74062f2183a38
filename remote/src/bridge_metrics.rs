//! Prometheus metrics of the head's Zenoh bridge.

use std::sync::LazyLock;

use prometheus::{
    IntCounter, IntCounterVec, IntGauge, register_int_counter, register_int_counter_vec,
    register_int_gauge,
};

/// Messages refused, by reason (`wire::Refusal::label`).
pub static REFUSED: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!(
        "bridge_refused_total",
        "Messages from remote peers refused (wrong config, duplicate id, malformed, unknown actor)",
        &["reason"]
    )
    .expect("metric registers once")
});
/// Remote actors connected now.
pub static ACTORS: LazyLock<IntGauge> = LazyLock::new(|| {
    register_int_gauge!(
        "bridge_remote_actors",
        "Remote actors connected to the bridge"
    )
    .expect("metric registers once")
});
/// Remote actors dropped after `remote.actor_timeout_s` of silence.
pub static DROPPED: LazyLock<IntCounter> = LazyLock::new(|| {
    register_int_counter!(
        "bridge_remote_dropped_total",
        "Remote actors dropped after remote.actor_timeout_s of silence"
    )
    .expect("metric registers once")
});
/// Transitions forwarded to the replay, by actor.
pub static TRANSITIONS: LazyLock<IntCounterVec> = LazyLock::new(|| {
    register_int_counter_vec!(
        "bridge_transitions_total",
        "Transitions of remote actors forwarded to the replay",
        &["actor"]
    )
    .expect("metric registers once")
});
/// Bytes of chunk messages received.
pub static WIRE_BYTES: LazyLock<IntCounter> = LazyLock::new(|| {
    register_int_counter!(
        "bridge_wire_bytes_total",
        "Bytes of transition chunks received over Zenoh"
    )
    .expect("metric registers once")
});
/// Weights payloads sent to remote actors.
pub static WEIGHTS_SERVED: LazyLock<IntCounter> = LazyLock::new(|| {
    register_int_counter!(
        "bridge_weights_served_total",
        "Weights payloads sent to remote actors"
    )
    .expect("metric registers once")
});
