//! One bridge service's queries and the loop that serves them, shared by the remote
//! actors' services and the remote learner's.

use std::time::Duration;

use unload_replay::Shutdown;
use zenoh::query::{Query, Queryable};

/// A bridge service's queries, in arrival order.
pub type Queries = Queryable<zenoh::handlers::FifoChannelHandler<Query>>;

/// Calls `turn` with each query of `queryable` (the `name` service) and with `None`
/// after 200 ms without one, until `shutdown` or the queryable closes.
pub fn serve_queries(
    name: &str,
    queryable: &Queries,
    shutdown: &Shutdown,
    mut turn: impl FnMut(Option<Query>),
) {
    while !shutdown.requested() {
        match queryable.recv_timeout(Duration::from_millis(200)) {
            Ok(query) => turn(query),
            Err(e) => {
                eprintln!("bridge: {name} queryable closed: {e}");
                return;
            }
        }
    }
}
