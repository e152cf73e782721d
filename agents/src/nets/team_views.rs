//! What the team network is given: a leader's view ([`LeaderView`]) as numbers, each visible
//! follower ([`TEAM_FOLLOWER_FEATURES`]) and each other visible leader
//! ([`TEAM_LEADER_FEATURES`]) relative to the leader and the anchor, and the leader's own
//! ([`TEAM_GLOBAL_FEATURES`]), in the mirrored frame; and batches of such views ([`TeamViews`]),
//! each with its own number of robots.

use super::dense::Real;
use crate::model::{leader_view, norm, ArenaState, Frame, HerdingParams, LeaderView};

/// Numbers per visible follower: f - l (2), |f - l|, f - anchor (2), |f - anchor|, outside the
/// success radius (0/1); in the mirrored frame.
pub const TEAM_FOLLOWER_FEATURES: usize = 7;
/// Numbers per other visible leader: l' - l (2), |l' - l|, l' - anchor (2), |l' - anchor|.
pub const TEAM_LEADER_FEATURES: usize = 6;
/// Numbers about the leader itself: l - anchor (2), |l - anchor|, its distances to the four
/// walls, the anchor's distances to its two nearest walls, a tenth of the followers it sees,
/// half the leaders it sees.
pub const TEAM_GLOBAL_FEATURES: usize = 11;

/// Appends the encoding of `view` (in the mirrored `frame`) to the three row buffers.
pub(crate) fn encode_view<T: Real>(
    view: &LeaderView,
    p: &HerdingParams,
    frame: Frame,
    followers: &mut Vec<T>,
    leaders: &mut Vec<T>,
    global: &mut Vec<T>,
) {
    let a = frame.point(p.anchor);
    let l = frame.point(view.me);
    for &f in &view.followers {
        let f = frame.point(f);
        let d = [f[0] - l[0], f[1] - l[1]];
        let g = [f[0] - a[0], f[1] - a[1]];
        let gn = norm(g);
        let out = if gn > p.herd_radius() { 1.0 } else { 0.0 };
        followers.extend([d[0], d[1], norm(d), g[0], g[1], gn, out].map(T::of_f64));
    }
    for &o in &view.leaders {
        let o = frame.point(o);
        let d = [o[0] - l[0], o[1] - l[1]];
        let g = [o[0] - a[0], o[1] - a[1]];
        leaders.extend([d[0], d[1], norm(d), g[0], g[1], norm(g)].map(T::of_f64));
    }
    let la = [l[0] - a[0], l[1] - a[1]];
    let counts = [0.1 * view.followers.len() as f64, 0.5 * view.leaders.len() as f64];
    let values = [la[0], la[1], norm(la), l[0], p.width - l[0], l[1], p.height - l[1], a[0], a[1], counts[0], counts[1]];
    global.extend(values.map(T::of_f64));
}

/// A batch of encoded views, each with its own number of followers and leaders.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TeamViews {
    /// Views in the batch.
    pub n: usize,
    /// Every view's follower rows, one after the other ([`TEAM_FOLLOWER_FEATURES`] each).
    pub follower_rows: Vec<f32>,
    /// Where view b's followers start (in rows): view b has rows `follower_start[b]..follower_start[b + 1]`.
    pub follower_start: Vec<usize>,
    /// Every view's leader rows ([`TEAM_LEADER_FEATURES`] each).
    pub leader_rows: Vec<f32>,
    /// Where view b's leaders start (in rows).
    pub leader_start: Vec<usize>,
    /// n x [`TEAM_GLOBAL_FEATURES`].
    pub global_rows: Vec<f32>,
}

impl TeamViews {
    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.n = 0;
        self.follower_rows.clear();
        self.leader_rows.clear();
        self.global_rows.clear();
        self.follower_start.clear();
        self.leader_start.clear();
    }

    fn open(&mut self) {
        if self.follower_start.is_empty() {
            self.follower_start.push(0);
            self.leader_start.push(0);
        }
    }

    /// Appends `view` (`frame` being `Frame::of(p)`).
    pub fn push_view(&mut self, view: &LeaderView, p: &HerdingParams, frame: Frame) {
        self.open();
        encode_view(view, p, frame, &mut self.follower_rows, &mut self.leader_rows, &mut self.global_rows);
        self.follower_start.push(self.follower_rows.len() / TEAM_FOLLOWER_FEATURES);
        self.leader_start.push(self.leader_rows.len() / TEAM_LEADER_FEATURES);
        self.n += 1;
    }

    /// Appends leader `leader`'s view of `s`.
    pub fn push(&mut self, s: &ArenaState, leader: usize, p: &HerdingParams, frame: Frame) {
        self.push_view(&leader_view(s, leader, p), p, frame);
    }

    /// Appends leader `leader`'s view of the raw state `raw` (F followers then the leaders, x
    /// and y, as the learner's replay keeps them).
    pub fn push_raw(&mut self, raw: &[f32], followers: usize, leader: usize, p: &HerdingParams, frame: Frame) {
        // a goal-conditioned input ends with the anchor, which is no leader
        let s = ArenaState::from_input(raw, followers, p.leaders);
        self.push(&s, leader, p, frame);
    }

    pub(crate) fn followers_of(&self, b: usize) -> std::ops::Range<usize> {
        self.follower_start[b]..self.follower_start[b + 1]
    }

    pub(crate) fn leaders_of(&self, b: usize) -> std::ops::Range<usize> {
        self.leader_start[b]..self.leader_start[b + 1]
    }
}
