//! The rewards of training: the paper's R_t = J(t) - J(t+1), the learner's potential-shaped
//! reward ([`shaped_reward`], of the model room, where a policy's lookahead reads it too), the
//! team's ([`team_reward`]), and which one a training leader reports ([`reward`]).

pub use crate::model::shaped_reward;
use crate::model::{self, ArenaState, HerdingParams, TargetKind, TrainParams};

/// The reward a training leader reports for the tick from `before` to `after`: the paper's
/// R_t = J(t) - J(t+1), or the learner's shaped reward ([`shaped_reward`]).
pub fn reward(before: &ArenaState, after: &ArenaState, h: &HerdingParams, t: &TrainParams) -> f64 {
    match t.target {
        TargetKind::GreedyNStep => shaped_reward(before, after, h, t),
        TargetKind::LambdaReturn | TargetKind::Bootstrapped => model::reward(before, after, h),
    }
}

/// The reward the team shares, the same for every leader: the learner's shaped reward
/// ([`shaped_reward`]) over all followers, seen or not.
pub fn team_reward(before: &ArenaState, after: &ArenaState, h: &HerdingParams, t: &TrainParams) -> f64 {
    shaped_reward(before, after, h, t)
}
