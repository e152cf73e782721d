//! The nets room: the Q-networks, above the model and the kernels. The paper's network
//! (qnet.rs); the set network (set_views.rs: its input, setnet.rs) and the team network
//! (team_views.rs: its input, teamnet.rs), built of the same set layers (sets.rs), the same
//! pooled head (head.rs) and the same dense blocks (dense.rs); their batch interface
//! (batch.rs, what the learner fits); any of the three as one Q-function (qfunction.rs); and the
//! Q-file with its checksum and loader (qfile.rs).

mod batch;
mod dense;
mod head;
mod qfile;
mod qfunction;
mod qnet;
mod set_views;
mod setnet;
mod sets;
mod team_views;
mod teamnet;

pub use batch::BatchQNet;
pub use dense::Real;
pub use qfile::{fnv1a, QFile, QFileError, QModel, FORMAT, FORMAT_VERSION};
pub use qfunction::{q_view, Layout, QFunction};
pub use qnet::{Grads, QNet};
pub use set_views::{encode, Views, FOLLOWER_FEATURES, GLOBAL_FEATURES};
pub use setnet::{Activations, Scratch, SetNet};
pub use team_views::{TeamViews, TEAM_FOLLOWER_FEATURES, TEAM_GLOBAL_FEATURES, TEAM_LEADER_FEATURES};
pub use teamnet::{TeamActivations, TeamNet, TeamScratch};
