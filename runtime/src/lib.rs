//! The swarm runtime: the processes of a run, each in its own module ([`world`], [`robot`],
//! [`learner`], [`supervisor`]), what they exchange ([`msg`] over [`transport`]), what they
//! leave ([`rundir`]), how the supervisor starts them ([`child`]), the scenario they all read
//! ([`scenario`]), the measurements ([`bench`]) and the `swarm` command line ([`cli`]).
#![warn(missing_docs)]

pub mod bench;
pub mod child;
pub mod cli;
pub mod learner;
pub mod msg;
pub mod os;
pub mod robot;
pub mod rundir;
pub mod scenario;
pub mod supervisor;
pub mod transport;
pub mod world;
