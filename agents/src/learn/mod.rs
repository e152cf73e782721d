//! The learn room: what trains a Q-network, above the networks. The one double DQN of the set
//! and team networks (doubleq.rs) with its replay (replay.rs), validation (validation.rs) and
//! hindsight relabelling (hindsight.rs) and the search bound's demonstrations
//! (demonstrations.rs), the paper's method (paper.rs), the optimisers
//! (optim.rs), the rewards (reward.rs), the learner that takes transitions in any order and
//! fits whole episodes (learner.rs), the training exploration (explore.rs) and the in-process
//! training driver (train.rs).

mod demonstrations;
mod doubleq;
mod explore;
mod hindsight;
mod learner;
mod optim;
mod paper;
mod replay;
mod reward;
mod train;
mod validation;

pub use demonstrations::{advise, demonstrate, demonstrations, Demonstration};
pub use doubleq::{DeepQ, DoubleQ, TeamQ};
pub use explore::Explorer;
pub use hindsight::{relabel, Relabelled};
pub use learner::{FitReport, Learner, LearnerError, Transition};
pub use optim::{Adam, Optimiser};
pub use paper::Sample;
pub use replay::{n_step_label, Replay};
pub use reward::{reward, shaped_reward, team_reward};
pub use train::{continue_in_process, q_input, train_in_process, train_start, training_heading};
pub use validation::{validate, validation_start, Validation};
