//! The agent's Q-networks on libtorch (tch), shared by the actors and the learner: the
//! ResNet43-8s critics ([`Architecture`]), where they run ([`Runtime`]), their
//! transport-neutral weights ([`PolicyWeights`], [`EncodedWeights`]), the critic loss
//! with its TD target and priorities ([`losses`]), and the checkpoint format.

pub mod checkpoint;
pub mod config;
pub mod device;
pub mod encoded_weights;
pub mod losses;
pub mod networks;
pub mod weights;

pub use checkpoint::{CheckpointMeta, checkpoint_exists, load_policy_weights, read_meta};
pub use config::{DeviceChoice, LearnerConfig, NetworkConfig, Precision};
pub use device::Runtime;
pub use encoded_weights::EncodedWeights;
pub use losses::Loss;
pub use networks::{Architecture, ParamSpec};
pub use weights::{MAX_ABS_WEIGHT, NamedTensor, PolicyWeights, WireFormat};
