//! The herding core every process of the swarm runs: the model of the spec, the Q-networks, the
//! learners, the policies and baselines, and the evaluator. Plain Rust: no IPC, no physics
//! engine, no rerun, so that tests, benchmarks and the robot processes share one implementation.
#![warn(missing_docs)]

pub mod eval;
pub mod learn;
pub mod model;
pub mod nets;
pub mod policy;

// TEMPORARY until the kernels room is merged: the old flat kernel files behind its paths.
pub mod mlp32;
pub mod peak;
mod setnet_kernels;
/// Temporary kernels room.
pub mod kernels {
    pub use crate::mlp32;
    pub use crate::peak;
    pub(crate) mod setnet {
        pub(crate) use crate::setnet_kernels::*;
        pub(crate) const FEATURES: usize = 8;
        pub(crate) const OUTPUTS: usize = 8;
    }
}
mod setnet {
    pub(crate) use crate::nets::FOLLOWER_FEATURES;
}
mod qnet {
    pub(crate) use crate::nets::{Grads, QNet};
}
#[cfg(test)]
mod rng {
    pub(crate) use crate::model::Rng;
}

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` through a temporary file and a rename, so that a reader (or a crash)
/// never sees half a file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!("tmp.{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}
