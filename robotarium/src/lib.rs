//! The Robotarium's GRITSbots in the swarm, and the way out to the testbed.
//!
//! - [`gritsbot`]: the robot as the Robotarium's simulator (`rps`) models it: the unicycle step
//!   at 0.033 s, the speed and wheel limits, the near-identity map from a single-integrator
//!   velocity to (v, omega).
//! - [`barrier`]: single-integrator barrier certificates with the arena's walls, one small QP
//!   per iteration solved by `clarabel`.
//! - [`UnicycleWorld`]: an [`agents::model::World`] of GRITSbots (`[run] kinematics =
//!   "unicycle"`): every command that plays episodes (the world process, `swarm eval`,
//!   `swarm rollout`, training) plays them on it, with the waypoint phase before each episode.
//! - [`export`]: a learned leader as a Robotarium experiment (`swarm export robotarium`).
#![warn(missing_docs)]

pub mod barrier;
pub mod export;
pub mod gritsbot;
mod world;

/// The most robots a Robotarium experiment holds (and so a unicycle world).
pub const MAX_ROBOTS: usize = 50;

pub use world::{staging, unicycle_worlds, UnicycleConfig, UnicycleStats, UnicycleWorld};
