//! The model room, the bottom of the crate: the herding model of docs/model.md (its dynamics, cost
//! and rewards, the learner's shaped one among them), its parameters and those of training, the
//! one random number generator, and the geometry every network and policy shares: the mirrored
//! frame and a leader's view. Nothing here knows of networks, learners or policies.

mod frame;
mod herding;
mod params;
mod rng;
mod shaping;
mod train_params;
mod view;
mod world;

pub use frame::Frame;
pub use herding::*;
pub use params::{HerdingParams, InvalidParam, LeaderStartRule, RadiusRule, Region};
pub use rng::{splitmix64, Rng, Stream};
pub use shaping::{pinned_fraction, shaped_reward};
pub use train_params::{NetworkKind, OptimiserKind, TargetKind, TrainParams};
pub use view::{leader_view, within_delta, LeaderView};
pub use world::{PointWorld, World, Worlds};
