//! A Q-function of any of the three architectures ([`QFunction`]: the paper's network, the set
//! network, the team network), what it takes to rebuild one from its flat parameters
//! ([`Layout`], the weights message), and the state as a Q-network sees it ([`q_view`]).

use super::qnet::QNet;
use super::set_views::FOLLOWER_FEATURES;
use super::setnet::SetNet;
use super::team_views::TEAM_FOLLOWER_FEATURES;
use super::teamnet::TeamNet;
use crate::model::{self, ArenaState, HerdingParams, LeaderView, NetworkKind, Rng, TrainParams, Vec2, HEADINGS};
use serde::{Deserialize, Serialize};

/// A Q-function of either architecture: the paper's network evaluated at each candidate leader
/// position (eq. 5), or the learner's set network with one output per heading.
#[derive(Debug, Clone, PartialEq)]
pub enum QFunction {
    /// The paper's 2F+2L-hidden-1 network.
    Paper(QNet),
    /// The permutation-invariant, leader-centric network ([`SetNet`]).
    Sets(SetNet),
    /// The team network: each leader on its own view ([`TeamNet`]).
    Team(TeamNet),
}

/// What it takes to rebuild a [`QFunction`] from its flat parameters (the weights message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Layout {
    /// The architecture.
    pub network: NetworkKind,
    /// Inputs: 2F + 2L for the paper's network, numbers per follower for the set and team networks.
    pub inputs: usize,
    /// Hidden units.
    pub hidden: usize,
    /// Units of the per-follower layer (set network; each per-robot layer of the team network;
    /// 0 for the paper's).
    pub embed: usize,
}

impl Layout {
    /// The layout that `t` trains for the world `h`.
    pub fn of(h: &HerdingParams, t: &TrainParams) -> Self {
        match t.network {
            NetworkKind::Paper => Self { network: NetworkKind::Paper, inputs: h.input_len(), hidden: t.hidden, embed: 0 },
            NetworkKind::Sets => Self { network: NetworkKind::Sets, inputs: FOLLOWER_FEATURES, hidden: t.hidden, embed: t.embed },
            NetworkKind::Team => Self { network: NetworkKind::Team, inputs: TEAM_FOLLOWER_FEATURES, hidden: t.hidden, embed: t.embed },
        }
    }
}

impl QFunction {
    /// Random initial weights of the layout `t` trains for `h`.
    pub fn random(h: &HerdingParams, t: &TrainParams, rng: &mut Rng) -> Self {
        match t.network {
            NetworkKind::Paper => Self::Paper(QNet::random(h.input_len(), t.hidden, rng)),
            NetworkKind::Sets => Self::Sets(SetNet::random(t.embed, t.hidden, rng)),
            NetworkKind::Team => Self::Team(TeamNet::random(t.embed, t.hidden, rng)),
        }
    }

    /// Its layout.
    pub fn layout(&self) -> Layout {
        match self {
            Self::Paper(n) => Layout { network: NetworkKind::Paper, inputs: n.inputs(), hidden: n.hidden(), embed: 0 },
            Self::Sets(n) => Layout { network: NetworkKind::Sets, inputs: FOLLOWER_FEATURES, hidden: n.hidden, embed: n.embed },
            Self::Team(n) => Layout { network: NetworkKind::Team, inputs: TEAM_FOLLOWER_FEATURES, hidden: n.hidden, embed: n.embed },
        }
    }

    /// Every parameter as f64 (the set network's f32 are exact in f64).
    pub fn flat(&self) -> Vec<f64> {
        match self {
            Self::Paper(n) => n.flat(),
            Self::Sets(n) => n.params.iter().map(|&x| x as f64).collect(),
            Self::Team(n) => n.params.iter().map(|&x| x as f64).collect(),
        }
    }

    /// The inverse of [`QFunction::flat`]; `None` when `v` does not fit `layout`.
    pub fn from_flat(layout: Layout, v: &[f64]) -> Option<Self> {
        match layout.network {
            NetworkKind::Paper => QNet::from_flat(layout.inputs, layout.hidden, v).map(Self::Paper),
            NetworkKind::Sets if layout.inputs == FOLLOWER_FEATURES => {
                // f32 parameters travel as f64: anything else is not a set network's
                if v.iter().any(|&x| x as f32 as f64 != x && x.is_finite()) {
                    return None;
                }
                SetNet::from_params(layout.embed, layout.hidden, v.iter().map(|&x| x as f32).collect()).map(Self::Sets)
            }
            NetworkKind::Sets => None,
            NetworkKind::Team if layout.inputs == TEAM_FOLLOWER_FEATURES => {
                if v.iter().any(|&x| x as f32 as f64 != x && x.is_finite()) {
                    return None;
                }
                TeamNet::from_params(layout.embed, layout.hidden, v.iter().map(|&x| x as f32).collect()).map(Self::Team)
            }
            NetworkKind::Team => None,
        }
    }

    /// Q of each heading of leader `leader` in `s` (the input `s` as the network sees it).
    pub fn heading_values(&self, s: &ArenaState, leader: usize, p: &HerdingParams, buf: &mut Vec<f64>) -> [f64; HEADINGS] {
        match self {
            Self::Paper(n) => n.heading_values(s, leader, p, buf),
            Self::Sets(n) => n.heading_values(s, leader, p),
            Self::Team(n) => n.heading_values(s, leader, p),
        }
    }

    /// Q of each heading of the leader whose view is `view`: the team network's values; `None`
    /// for the other architectures, which need the whole state.
    pub fn view_values(&self, view: &LeaderView, p: &HerdingParams) -> Option<[f64; HEADINGS]> {
        match self {
            Self::Team(n) => Some(n.view_values(view, p)),
            Self::Paper(_) | Self::Sets(_) => None,
        }
    }

    /// Number of parameters.
    pub fn param_count(&self) -> usize {
        match self {
            Self::Paper(n) => n.param_count(),
            Self::Sets(n) => n.params.len(),
            Self::Team(n) => n.params.len(),
        }
    }
}

/// The state as the Q-network of `sort` sees it: followers ordered by distance to the anchor
/// when `sort` is set (beyond the paper), unchanged otherwise.
pub fn q_view(s: &ArenaState, sort: bool, anchor: Vec2) -> std::borrow::Cow<'_, ArenaState> {
    if !sort {
        return std::borrow::Cow::Borrowed(s);
    }
    let mut t = s.clone();
    t.followers.sort_by(|a, b| model::cost(*a, anchor).total_cmp(&model::cost(*b, anchor)));
    std::borrow::Cow::Owned(t)
}
