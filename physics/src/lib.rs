//! The rapier2d world of the swarm: the walled arena, one disc per robot, the tick's substeps.
//!
//! A [`RapierArena`] holds one arena of the herding model (docs/model.md) as a rapier2d simulation: four static
//! wall boxes around `[0, W] x [0, H]` and one dynamic body per robot (leaders first, then
//! followers). Every tick the robots' commanded velocities are capped at the model's speed limits,
//! cleaned of NaN and infinity, passed through the model's wall rule and integrated in substeps.
//! With collisions on, a deterministic correction pass then makes the invariants exact: no two
//! discs overlap and every disc lies inside the arena. With collisions off the robots are points
//! and the world reproduces [`agents::model::step`] up to f32 rounding.
//!
//! ```
//! use agents::model::{follower_velocity, leader_velocity, ArenaState, HerdingParams};
//! use physics::{PhysicsConfig, RapierArena};
//!
//! let p = HerdingParams::default();
//! let mut arena = RapierArena::new(&p, PhysicsConfig::default(), 1, 1);
//! arena.reset(&ArenaState { leaders: vec![[2.0, 1.0]], followers: vec![[1.5, 1.0]] });
//! let s = arena.state();
//! let fv = follower_velocity(s.followers[0], &s.leaders, &p);
//! let report = arena.step(&[leader_velocity(4, &p)], &[fv]); // heading 4: the leader moves to -x
//! assert_eq!(report.rejected, 0);
//! let s = arena.state();
//! assert!((s.leaders[0][0] - 1.9).abs() < 1e-5);
//! assert!((s.followers[0][0] - 1.45).abs() < 1e-5);
//! ```
#![warn(missing_docs)]

mod arena;
mod correction;

pub use arena::{rapier_worlds, PhysicsConfig, RapierArena, TickReport};
