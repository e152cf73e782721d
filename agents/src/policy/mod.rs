//! The policy room: leader policies, above the networks and the learners. The policy trait and
//! the random baseline (rule.rs), greedy on a Q-network (greedy.rs), the network with a lookahead in the
//! known model, expert iteration's expert (lookahead.rs), the hand-made baselines
//! (baselines.rs: one-step, drive, the planner, the split), the policies of a leader's own view
//! (views.rs), the search upper bound with the known model, a measurement tool (search.rs), and the names a scenario gives policies (spec.rs).

mod baselines;
mod greedy;
mod lookahead;
mod rule;
mod search;
mod spec;
mod views;

pub use baselines::{heading_towards, Drive, OneStep, Planner, Split};
pub use greedy::Greedy;
pub use lookahead::{Lookahead, LookaheadPolicy};
pub use rule::{Policy, RandomPolicy};
pub use search::{step_move, Score, SearchBound, WAIT};
pub use spec::{decentralised, PolicySpec, LOOKAHEAD_DEFAULT, PLAN_DEFAULT, SEARCH_DEFAULT};
pub use views::{Decentralised, InView, TeamGreedy, ViewPolicy};
