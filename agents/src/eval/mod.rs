//! The evaluation room, the top of the crate: the evaluation protocol of docs/model.md, run on any
//! policy (protocol.rs), and the tests that train and then evaluate.

mod protocol;

pub use protocol::{eval_start, eval_world, evaluate, evaluate_with, run_episode, wilson, EpisodeOutcome, EvalConfig, EvalReport};
