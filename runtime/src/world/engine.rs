//! The arenas the world steps: rapier2d discs and walls, or the paper's point masses. The same
//! builder serves `swarm eval`, the learner's validations and in-process training, so that an
//! in-process figure is a figure of the world the processes run in.

use crate::msg::Pose;
use crate::scenario::{Engine, Scenario};
use agents::model::{ArenaState, Worlds};
use physics::PhysicsConfig;

/// The builder of `scenario`'s arenas: its engine, collisions and substeps.
pub fn worlds(scenario: &Scenario) -> Worlds {
    match scenario.run.engine {
        Engine::Rapier => physics::rapier_worlds(PhysicsConfig { collisions: scenario.run.collisions, substeps: scenario.run.substeps }),
        Engine::Ideal => Worlds::points(),
    }
}

/// The poses of a state, leaders first.
pub(super) fn poses_of(s: &ArenaState) -> impl Iterator<Item = Pose> + '_ {
    s.leaders.iter().chain(s.followers.iter()).map(|p| Pose { x: p[0], y: p[1] })
}
