//! The Q-file: a network with the layout it was trained for ([`QModel`]), saved as a small
//! self-describing JSON file ([`QFile`]) with an FNV-1a checksum of its layout and parameters,
//! and the loader that tells a damaged file from one of another layout ([`QFileError`]).

use super::qfunction::{Layout, QFunction};
use super::set_views::FOLLOWER_FEATURES;
use super::setnet::SetNet;
use super::team_views::TEAM_FOLLOWER_FEATURES;
use super::teamnet::TeamNet;
use crate::model::{ArenaState, HerdingParams, NetworkKind, Rng};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// The file format tag of a saved network.
pub const FORMAT: &str = "swarm-qnet";
/// The version of that format.
pub const FORMAT_VERSION: u32 = 1;

/// The JSON form of a saved network: the layout it expects, its parameters and their checksum.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`].
    pub version: u32,
    /// The architecture (files without it are the paper's).
    #[serde(default = "paper_network")]
    pub network: NetworkKind,
    /// Followers F the input was laid out for (the set network takes any number).
    pub followers: usize,
    /// Leaders L the input was laid out for.
    pub leaders: usize,
    /// Inputs: 2F + 2L (paper), numbers per follower (sets, team).
    pub inputs: usize,
    /// Hidden units.
    pub hidden: usize,
    /// Units of the per-follower layer (sets).
    #[serde(default)]
    pub embed: usize,
    /// Followers were sorted by distance to the anchor in the input.
    #[serde(default)]
    pub sort_followers: bool,
    /// Parameters in [`QFunction::flat`] order.
    pub params: Vec<f64>,
    /// FNV-1a of the layout and the parameters' bits ([`QFile::digest`]), in hex; files
    /// written before it existed have none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checksum: Option<String>,
}

fn paper_network() -> NetworkKind {
    NetworkKind::Paper
}

/// FNV-1a, 64 bits: a checksum of bytes (not a defence against tampering).
pub fn fnv1a(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

impl QFile {
    /// The checksum of what the file says: its layout numbers and its parameters' bits.
    pub fn digest(&self) -> String {
        let head =
            [self.followers, self.leaders, self.inputs, self.hidden, self.embed, self.sort_followers as usize, self.network as usize];
        let bytes = head.iter().flat_map(|v| (*v as u64).to_le_bytes()).chain(self.params.iter().flat_map(|v| v.to_bits().to_le_bytes()));
        format!("{:016x}", fnv1a(bytes))
    }
}

/// Why a Q-file could not be used.
#[derive(Debug)]
pub enum QFileError {
    /// The file could not be read or written.
    Io(String, std::io::Error),
    /// The file is not valid JSON of a Q-file.
    Parse(String, serde_json::Error),
    /// The file's contents do not match its checksum: it was damaged after it was written.
    Corrupted(String, String),
    /// The file is a Q-file, but for another layout or format, or its values are unusable.
    Layout(String, String),
}

impl fmt::Display for QFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(p, e) => write!(f, "Q-file {p}: {e}"),
            Self::Parse(p, e) => write!(f, "Q-file {p} is not a swarm Q-network file: {e}"),
            Self::Corrupted(p, why) => write!(f, "Q-file {p} is corrupted: {why}"),
            Self::Layout(p, why) => write!(f, "Q-file {p}: {why}"),
        }
    }
}

impl std::error::Error for QFileError {}

/// A network with the layout it was trained for.
#[derive(Debug, Clone, PartialEq)]
pub struct QModel {
    /// The network.
    pub net: QFunction,
    /// Followers F of the layout.
    pub followers: usize,
    /// Leaders L of the layout.
    pub leaders: usize,
    /// Followers sorted by distance to the anchor in the input.
    pub sort_followers: bool,
}

impl QModel {
    /// The file form.
    pub fn to_file(&self) -> QFile {
        let layout = self.net.layout();
        let mut f = QFile {
            format: FORMAT.into(),
            version: FORMAT_VERSION,
            network: layout.network,
            followers: self.followers,
            leaders: self.leaders,
            inputs: layout.inputs,
            hidden: layout.hidden,
            embed: layout.embed,
            sort_followers: self.sort_followers,
            params: self.net.flat(),
            checksum: None,
        };
        f.checksum = Some(f.digest());
        f
    }

    /// Writes the JSON file.
    pub fn save(&self, path: &Path) -> Result<(), QFileError> {
        let name = path.display().to_string();
        let text = serde_json::to_string_pretty(&self.to_file()).map_err(|e| QFileError::Parse(name.clone(), e))?;
        crate::write_atomic(path, text.as_bytes()).map_err(|e| QFileError::Io(name, e))
    }

    /// Reads a JSON file, checking it describes itself consistently.
    pub fn load(path: &Path) -> Result<Self, QFileError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| QFileError::Io(name.clone(), e))?;
        let f: QFile = serde_json::from_str(&text).map_err(|e| QFileError::Parse(name.clone(), e))?;
        Self::from_file(&name, f)
    }

    /// Checks a parsed file and builds the model.
    pub fn from_file(name: &str, f: QFile) -> Result<Self, QFileError> {
        let layout = |why: String| QFileError::Layout(name.to_string(), why);
        if f.format != FORMAT || f.version != FORMAT_VERSION {
            return Err(layout(format!("format {:?} version {}, expected {FORMAT:?} version {FORMAT_VERSION}", f.format, f.version)));
        }
        if let Some(sum) = &f.checksum {
            let actual = f.digest();
            if *sum != actual {
                return Err(QFileError::Corrupted(name.to_string(), format!("checksum {sum} written, {actual} read")));
            }
        }
        let expected = match f.network {
            NetworkKind::Paper => {
                if f.inputs != 2 * (f.followers + f.leaders) {
                    return Err(layout(format!("inputs = {} but 2F + 2L = {}", f.inputs, 2 * (f.followers + f.leaders))));
                }
                f.inputs * f.hidden + 2 * f.hidden + 1
            }
            NetworkKind::Sets => {
                if f.inputs != FOLLOWER_FEATURES {
                    return Err(layout(format!("inputs = {} but the set network takes {FOLLOWER_FEATURES} per follower", f.inputs)));
                }
                SetNet::param_count(f.embed, f.hidden)
            }
            NetworkKind::Team => {
                if f.inputs != TEAM_FOLLOWER_FEATURES {
                    return Err(layout(format!("inputs = {} but the team network takes {TEAM_FOLLOWER_FEATURES} per follower", f.inputs)));
                }
                TeamNet::param_count(f.embed, f.hidden)
            }
        };
        if f.params.iter().any(|v| !v.is_finite()) {
            return Err(layout("a parameter is not finite".into()));
        }
        let l = Layout { network: f.network, inputs: f.inputs, hidden: f.hidden, embed: f.embed };
        let net = QFunction::from_flat(l, &f.params).ok_or_else(|| {
            layout(format!("{} parameters, expected {expected} for {} inputs x {} hidden", f.params.len(), f.inputs, f.hidden))
        })?;
        let model = Self { net, followers: f.followers, leaders: f.leaders, sort_followers: f.sort_followers };
        // parameters each finite can still overflow: the values of a start state must be
        let p = HerdingParams { followers: f.followers.max(1), leaders: f.leaders.max(1), ..Default::default() };
        let probe = ArenaState::random(&p, &mut Rng::new(0));
        let q = model.net.heading_values(&probe, 0, &p, &mut vec![]);
        if q.iter().any(|v| !v.is_finite()) {
            return Err(layout(format!("its Q-values are not finite ({:?} for a start state)", q[0])));
        }
        Ok(model)
    }

    /// Errs when this model cannot drive the world `p`: the paper's network was laid out for one
    /// number of followers and leaders; the set network takes any.
    pub fn check_layout(&self, p: &HerdingParams) -> Result<(), String> {
        if matches!(self.net, QFunction::Paper(_)) && (self.followers != p.followers || self.leaders != p.leaders) {
            return Err(format!(
                "the Q-network was trained for {} followers and {} leaders, the scenario has {} followers and {} leaders",
                self.followers, self.leaders, p.followers, p.leaders
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nets::QNet;

    #[test]
    fn save_load_round_trip_and_layout_errors() {
        let dir = std::env::temp_dir().join(format!("swarm-qnet-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("q.json");
        let m = QModel { net: QFunction::Paper(QNet::random(12, 10, &mut Rng::new(2))), followers: 5, leaders: 1, sort_followers: false };
        m.save(&path).unwrap();
        let back = QModel::load(&path).unwrap();
        assert_eq!(back, m);
        let mut p = HerdingParams::default();
        assert!(back.check_layout(&p).is_ok());
        p.followers = 6;
        let e = back.check_layout(&p).unwrap_err();
        assert!(e.contains("5 followers") && e.contains("6 followers"), "{e}");
        // a file whose inputs disagree with F and L
        let mut f = m.to_file();
        f.inputs = 14;
        f.checksum = Some(f.digest());
        let e = QModel::from_file("x", f).unwrap_err().to_string();
        assert!(e.contains("inputs = 14"), "{e}");
        let mut f = m.to_file();
        f.params.pop();
        f.checksum = None;
        let e = QModel::from_file("x", f).unwrap_err().to_string();
        assert!(e.contains("140 parameters, expected 141"), "{e}");
        // one parameter changed after writing: corrupted, not incompatible
        let mut f = m.to_file();
        f.params[7] = f64::from_bits(f.params[7].to_bits() ^ 1);
        assert!(matches!(QModel::from_file("x", f), Err(QFileError::Corrupted(..))));
        // every parameter 1e308, consistently written: finite numbers whose Q-values are not
        let mut f = m.to_file();
        f.params.iter_mut().for_each(|v| *v = 1e308);
        f.checksum = Some(f.digest());
        let e = QModel::from_file("x", f).unwrap_err().to_string();
        assert!(e.contains("Q-values are not finite"), "{e}");
        // a set network saves and loads too, and drives any number of followers
        let sets = QModel { net: QFunction::Sets(SetNet::random(4, 6, &mut Rng::new(3))), followers: 5, leaders: 1, sort_followers: false };
        sets.save(&path).unwrap();
        let back = QModel::load(&path).unwrap();
        assert_eq!(back, sets);
        assert!(back.check_layout(&HerdingParams { followers: 9, ..Default::default() }).is_ok());
        std::fs::write(&path, "{\"format\": 3}").unwrap();
        assert!(matches!(QModel::load(&path), Err(QFileError::Parse(..))));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
