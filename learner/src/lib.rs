//! Deep Q-learning from pixels on libtorch (tch): the ResNet43-8s critics
//! ([`Architecture`]), the clipped double-Q loss ([`losses`]), the update step
//! ([`Learner`]), the actors' policy ([`ActorPolicy`]) with its transport-neutral
//! weights ([`PolicyWeights`]), and checkpoints.

mod adam;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod encoded_weights;
pub mod learning;
pub mod losses;
pub mod networks;
pub mod policy;
pub mod weights;

pub use adam::Adam;
pub use checkpoint::{CheckpointMeta, checkpoint_exists, load_policy_weights, read_meta};
pub use config::{DeviceChoice, LearnerConfig, NetworkConfig, Precision};
pub use device::Runtime;
pub use encoded_weights::EncodedWeights;
pub use learning::{Learner, UpdateStats};
pub use networks::{Architecture, ParamSpec};
pub use policy::ActorPolicy;
pub use weights::{NamedTensor, PolicyWeights, WireFormat};
