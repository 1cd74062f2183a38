//! Joint-space control: timed joint trajectories and the PD controller that tracks them.

mod pd;
mod trajectory;

pub use pd::{JointState, PdController};
pub use trajectory::{JointTrajectory, Reference};
