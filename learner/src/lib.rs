//! The learner: the update step of the clipped double-Q critics ([`Learner`], Adam, its
//! checkpoint) and the one learner loop of every deployment ([`learning_loop`]: sample,
//! update, send priorities, publish weights, evaluate, checkpoint) and its Prometheus
//! [`metrics`]; [`bench`] times its hot paths.

mod adam;
pub mod bench;
mod checkpoint;
pub mod learning;
pub mod learning_loop;
pub mod metrics;
pub mod random_shift;
mod reset;

pub use adam::Adam;
pub use learning::{Learner, UpdateStats};
