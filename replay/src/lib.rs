//! Ape-X prioritized experience replay (Horgan et al. 2018; Schaul et al. 2016).
//!
//! Knows the transition layout and nothing of networks or of the simulator.

pub mod batch;
pub mod transition;

pub use batch::{Batch, SampleKey};
pub use transition::{MASK_WORDS, NUM_ACTIONS, OBS_BYTES, OBS_SIDE, Transition, WorkspaceMask};
