//! A learner checkpoint: the learner's whole state (network, optimiser, training set, random
//! stream, counters), so that a learner started from it continues exactly where it stopped.

use crate::scenario::Scenario;
use agents::learn::Learner;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The checkpoint file's format tag.
pub const CHECKPOINT_FORMAT: &str = "swarm-learner-checkpoint";
/// The checkpoint file's version.
pub const CHECKPOINT_VERSION: u32 = 5;
/// The first bytes of a checkpoint file.
const MAGIC: &[u8; 8] = b"SWARMCKP";

/// Why a checkpoint cannot be written, read or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read or written.
    #[error("cannot {what} checkpoint {}: {source}", .path.display())]
    Io {
        /// read or write.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS's error.
        source: std::io::Error,
    },
    /// The file is not a checkpoint at all.
    #[error("{} is not a swarm learner checkpoint (it does not start with \"SWARMCKP\")", .0.display())]
    NotACheckpoint(PathBuf),
    /// A checkpoint of another version of this format.
    #[error("{}: checkpoint version {found}, this swarm reads version {CHECKPOINT_VERSION}", .path.display())]
    Version {
        /// The file.
        path: PathBuf,
        /// Its version.
        found: u32,
    },
    /// Damaged: its checksum does not match, or it does not decode.
    #[error("{} is corrupted: {why}", .path.display())]
    Corrupted {
        /// The file.
        path: PathBuf,
        /// What did not match.
        why: String,
    },
    /// Sound, but made for another world, protocol, seed or number of arenas.
    #[error("{0}")]
    Incompatible(String),
    /// It could not be encoded.
    #[error("cannot encode the checkpoint: {0}")]
    Encode(String),
}

/// A learner checkpoint, as written to disk: [`MAGIC`], the version (u32), the FNV-1a checksum
/// of the body (u64), then the body (bincode), so that a loader can tell a file that is not a
/// checkpoint, one of another version, a damaged one and one of another scenario apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// Format version.
    pub version: u32,
    /// The run seed the learner was made with.
    pub seed: u64,
    /// Arenas per round of the run that wrote it.
    pub arenas: usize,
    /// The world its episodes were played in ([`agents::model::Worlds::name`]).
    pub world: String,
    /// The learner's whole state.
    pub learner: Learner,
}

impl Checkpoint {
    /// The checkpoint of `learner` in a run of `s`.
    pub fn of(learner: &Learner, s: &Scenario) -> Self {
        Self {
            format: CHECKPOINT_FORMAT.into(),
            version: CHECKPOINT_VERSION,
            seed: s.seed,
            arenas: s.run.arenas,
            world: s.worlds().name().into(),
            learner: learner.clone(),
        }
    }

    /// Writes it atomically to each of `paths`, in order (encoded once).
    pub fn save(&self, paths: &[&Path]) -> Result<(), CheckpointError> {
        let body = bincode::serialize(self).map_err(|e| CheckpointError::Encode(e.to_string()))?;
        let mut bytes = Vec::with_capacity(body.len() + 20);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&CHECKPOINT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&agents::nets::fnv1a(body.iter().copied()).to_le_bytes());
        bytes.extend_from_slice(&body);
        for path in paths {
            agents::write_atomic(path, &bytes).map_err(|source| CheckpointError::Io { what: "write", path: path.to_path_buf(), source })?;
        }
        Ok(())
    }

    /// Reads one, checking its format, version and checksum.
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let p = || path.to_path_buf();
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { what: "read", path: p(), source })?;
        if bytes.len() < 20 || &bytes[..8] != MAGIC {
            return Err(CheckpointError::NotACheckpoint(p()));
        }
        let word = |at: usize, n: usize| bytes[at..at + n].iter().rev().fold(0u64, |v, &b| (v << 8) | b as u64);
        let version = word(8, 4) as u32;
        if version != CHECKPOINT_VERSION {
            return Err(CheckpointError::Version { path: p(), found: version });
        }
        let body = &bytes[20..];
        let (written, actual) = (word(12, 8), agents::nets::fnv1a(body.iter().copied()));
        if written != actual {
            return Err(CheckpointError::Corrupted { path: p(), why: format!("checksum {written:016x} written, {actual:016x} read") });
        }
        let c: Checkpoint = bincode::deserialize(body)
            .map_err(|e| CheckpointError::Corrupted { path: p(), why: format!("its checksum matches but it does not decode: {e}") })?;
        if c.format != CHECKPOINT_FORMAT || c.version != CHECKPOINT_VERSION {
            return Err(CheckpointError::Version { path: p(), found: c.version });
        }
        Ok(c)
    }

    /// Errs when the checkpoint was made for another world or protocol than `s`.
    pub fn check(&self, s: &Scenario) -> Result<(), CheckpointError> {
        let bad = |m: String| Err(CheckpointError::Incompatible(m));
        if self.learner.herding() != &s.herding || self.learner.train_params() != &s.train {
            return bad("the checkpoint was made with other [herding] or [train] settings than this scenario".into());
        }
        if self.seed != s.seed || self.arenas != s.run.arenas {
            return bad(format!(
                "the checkpoint was made with seed {} and {} arenas; this run has seed {} and {} arenas",
                self.seed, self.arenas, s.seed, s.run.arenas
            ));
        }
        let world = s.worlds();
        if self.world != world.name() {
            return bad(format!("the checkpoint was trained in the world `{}`; this run plays in `{}`", self.world, world.name()));
        }
        if !self.learner.episodes_fitted().is_multiple_of(s.run.arenas as u64) {
            return bad(format!(
                "the checkpoint is at episode {}, not a round boundary of {} arenas",
                self.learner.episodes_fitted(),
                s.run.arenas
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_damaged_file_is_told_from_a_foreign_one_and_from_another_run() {
        let s = Scenario::default();
        let dir = std::env::temp_dir().join(format!("swarm-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.bin");
        let c = Checkpoint::of(&Learner::new(s.herding.clone(), s.train.clone(), s.seed), &s);
        c.save(&[&path]).unwrap();
        let back = Checkpoint::load(&path).unwrap();
        assert_eq!(back, c);
        back.check(&s).unwrap();
        let mut other = s.clone();
        other.seed += 1;
        assert!(matches!(back.check(&other), Err(CheckpointError::Incompatible(_))));
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        std::fs::write(&path, &bytes).unwrap();
        let e = Checkpoint::load(&path).unwrap_err();
        assert!(matches!(e, CheckpointError::Corrupted { .. }) && e.to_string().contains("checksum"), "{e}");
        std::fs::write(&path, b"{}").unwrap();
        assert!(matches!(Checkpoint::load(&path), Err(CheckpointError::NotACheckpoint(_))));
        assert!(matches!(Checkpoint::load(&dir.join("none.bin")), Err(CheckpointError::Io { .. })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
