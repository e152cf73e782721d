//! The arenas' poses as the world publishes them. The arenas themselves are built by
//! [`crate::scenario::Scenario::worlds`]: rapier2d discs and walls, or the paper's point masses.

use crate::msg::Pose;
use agents::model::ArenaState;

/// The poses of a state, leaders first.
pub(super) fn poses_of(s: &ArenaState) -> impl Iterator<Item = Pose> + '_ {
    s.leaders.iter().chain(s.followers.iter()).map(|p| Pose { x: p[0], y: p[1] })
}
