//! What the set network is given: leader `leader`'s view of a state as numbers, each follower
//! relative to the leader and the anchor ([`FOLLOWER_FEATURES`]) and the leader's own
//! ([`GLOBAL_FEATURES`]), all in the mirrored frame; and batches of such views ([`Views`]),
//! pushed from states or from the replay's raw f32 states.

use super::dense::Real;
use crate::model::{norm, ArenaState, Frame, HerdingParams, Vec2};

/// Numbers per follower: f - l (2), |f - l|, f - anchor (2), |f - anchor|, within delta of the
/// leader (0/1), outside the success radius (0/1); all in the mirrored frame.
pub const FOLLOWER_FEATURES: usize = 8;
/// Numbers about the leader: l - anchor (2), |l - anchor|, its distances to the four walls,
/// the anchor's distances to its two nearest walls.
pub const GLOBAL_FEATURES: usize = 9;

/// Writes leader `leader`'s view of `s` into `followers` (F rows of [`FOLLOWER_FEATURES`]) and
/// `global` ([`GLOBAL_FEATURES`]).
pub fn encode<T: Real>(s: &ArenaState, leader: usize, p: &HerdingParams, followers: &mut [T], global: &mut [T]) {
    encode_points(s.followers.iter().copied(), s.leaders[leader], p, Frame::of(p), followers, global);
}

/// [`encode`] of the leader at `leader` and the followers at `points`, `frame` being
/// `Frame::of(p)`.
fn encode_points<T: Real>(
    points: impl Iterator<Item = Vec2>,
    leader: Vec2,
    p: &HerdingParams,
    frame: Frame,
    followers: &mut [T],
    global: &mut [T],
) {
    let a = frame.point(p.anchor);
    let l = frame.point(leader);
    for (f, row) in points.zip(followers.chunks_exact_mut(FOLLOWER_FEATURES)) {
        let f = frame.point(f);
        let d = [f[0] - l[0], f[1] - l[1]];
        let g = [f[0] - a[0], f[1] - a[1]];
        let (dn, gn) = (norm(d), norm(g));
        let inside = if dn <= p.delta { 1.0 } else { 0.0 };
        let out = if gn > p.herd_radius() { 1.0 } else { 0.0 };
        for (x, v) in row.iter_mut().zip([d[0], d[1], dn, g[0], g[1], gn, inside, out]) {
            *x = T::of_f64(v);
        }
    }
    let la = [l[0] - a[0], l[1] - a[1]];
    let values = [la[0], la[1], norm(la), l[0], p.width - l[0], l[1], p.height - l[1], a[0], a[1]];
    for (x, v) in global.iter_mut().zip(values) {
        *x = T::of_f64(v);
    }
}

/// A batch of encoded views: `n` views of `followers` followers each.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Views {
    /// Views in the batch.
    pub n: usize,
    /// Followers per view.
    pub followers: usize,
    /// n x F x [`FOLLOWER_FEATURES`], row-major.
    pub follower_rows: Vec<f32>,
    /// n x [`GLOBAL_FEATURES`], row-major.
    pub global_rows: Vec<f32>,
}

impl Views {
    /// An empty batch for views of `followers` followers.
    pub fn new(followers: usize) -> Self {
        Self { n: 0, followers, follower_rows: vec![], global_rows: vec![] }
    }

    /// Empties the batch, keeping its memory.
    pub fn clear(&mut self) {
        self.n = 0;
        self.follower_rows.clear();
        self.global_rows.clear();
    }

    /// Appends leader `leader`'s view of `s`.
    pub fn push(&mut self, s: &ArenaState, leader: usize, p: &HerdingParams) {
        debug_assert_eq!(s.followers.len(), self.followers);
        let (fo, go) = (self.follower_rows.len(), self.global_rows.len());
        self.follower_rows.resize(fo + self.followers * FOLLOWER_FEATURES, 0.0);
        self.global_rows.resize(go + GLOBAL_FEATURES, 0.0);
        encode(s, leader, p, &mut self.follower_rows[fo..], &mut self.global_rows[go..]);
        self.n += 1;
    }

    /// Appends leader `leader`'s view of the raw state `raw` (followers then leaders, x and y,
    /// as the learner's replay keeps them), `frame` being `Frame::of(p)`: the same numbers as
    /// [`Views::push`] of that state, without building it.
    pub fn push_raw(&mut self, raw: &[f32], leader: usize, p: &HerdingParams, frame: Frame) {
        let point = |c: &[f32]| [c[0] as f64, c[1] as f64];
        let (followers, leaders) = raw.split_at(2 * self.followers);
        let (fo, go) = (self.follower_rows.len(), self.global_rows.len());
        self.follower_rows.resize(fo + self.followers * FOLLOWER_FEATURES, 0.0);
        self.global_rows.resize(go + GLOBAL_FEATURES, 0.0);
        let points = followers.chunks_exact(2).map(point);
        encode_points(points, point(&leaders[2 * leader..]), p, frame, &mut self.follower_rows[fo..], &mut self.global_rows[go..]);
        self.n += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Region, Rng};

    fn bits(x: &[f32]) -> Vec<u32> {
        x.iter().map(|x| x.to_bits()).collect()
    }

    fn random_state(p: &HerdingParams, rng: &mut Rng) -> ArenaState {
        ArenaState::random(p, rng)
    }

    /// A view pushed from the replay's raw f32 state is the view of that state.
    #[test]
    fn raw_views_are_the_views_of_their_states() {
        let mut rng = Rng::new(4);
        for anchor in [[0.0, 0.0], [3.0, 0.0], [0.0, 2.0], [3.0, 2.0]] {
            for followers in [1, 5, 8, 11] {
                // followers over the whole arena: inside and outside delta and the success radius
                let region = Region { min: [0.0, 0.0], max: [3.0, 2.0] };
                let p = HerdingParams { followers, leaders: 3, anchor, follower_start: region, ..Default::default() };
                let (mut a, mut b) = (Views::new(followers), Views::new(followers));
                for leader in 0..3 {
                    let mut raw = vec![];
                    random_state(&p, &mut rng).write_input(&mut raw);
                    let raw: Vec<f32> = raw.iter().map(|&x| x as f32).collect();
                    let point = |c: &[f32]| [c[0] as f64, c[1] as f64];
                    let (f, l) = raw.split_at(2 * followers);
                    let s = ArenaState { followers: f.chunks(2).map(point).collect(), leaders: l.chunks(2).map(point).collect() };
                    a.push(&s, leader, &p);
                    b.push_raw(&raw, leader, &p, Frame::of(&p));
                }
                assert_eq!((bits(&a.follower_rows), bits(&a.global_rows), a.n), (bits(&b.follower_rows), bits(&b.global_rows), b.n));
                let flags: Vec<f32> = a.follower_rows.iter().skip(6).step_by(FOLLOWER_FEATURES).copied().collect();
                assert!(followers < 5 || (flags.contains(&0.0) && flags.contains(&1.0)), "{flags:?}");
            }
        }
    }
}
