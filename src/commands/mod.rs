//! One module per subcommand; each exposes `Args` (clap) and `run(Args)`. `role` holds
//! what the process roles share.

pub mod ablation;
pub mod actor;
pub mod bridge;
pub mod eval;
pub mod generalize;
pub mod learner;
pub mod replay;
pub mod replay_actor;
pub mod replay_learner;
pub mod role;
pub mod scenes;
pub mod sim;
pub mod soak;
pub mod train;
