//! The herding core every process of the swarm runs: the model of the spec, the Q-networks, the
//! learners, the policies and baselines, and the evaluator. Plain Rust: no IPC, no physics
//! engine, no rerun, so that tests, benchmarks and the robot processes share one implementation.
#![warn(missing_docs)]

pub mod dqn;
pub mod eval;
pub mod kernels;
pub mod learner;
pub mod model;
pub mod params;
pub mod policy;
pub mod qnet;
pub mod rng;
pub mod setnet;
pub mod team;
pub mod teamq;
pub mod train;

pub use kernels::{mlp32, peak};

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
