//! The swarm runtime: scenarios, message types, service naming, the tick protocol, the supervisor
//! and the process loops of the world, the robots and the learner; and the `swarm` command line.
#![warn(missing_docs)]

pub mod bench;
pub mod cli;
pub mod doorbell;
pub mod ipc;
pub mod learner;
pub mod msg;
pub mod robot;
pub mod scenario;
pub mod supervisor;
pub mod world;
