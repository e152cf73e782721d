//! The policy room: leader policies, above the networks and the learners. The policy trait and
//! the random baseline (rule.rs), greedy on a Q-network (greedy.rs), the hand-made baselines
//! (baselines.rs: one-step, drive, the planner, the split), the policies of a leader's own view
//! (views.rs), and the names a scenario gives policies (spec.rs).

mod baselines;
mod greedy;
mod rule;
mod spec;
mod views;

pub use baselines::{heading_towards, Drive, OneStep, Planner, Split};
pub use greedy::Greedy;
pub use rule::{Policy, RandomPolicy};
pub use spec::{decentralised, PolicySpec, PLAN_DEFAULT};
pub use views::{Decentralised, InView, TeamGreedy, ViewPolicy};
