//! The hand-made baselines: one-step greedy with the known model, "drive", the planner, and for
//! several leaders with full sight the split of the flock.

use super::rule::Policy;
use crate::model::{self, argmax, argmin, ArenaState, HerdingParams, Rng, Vec2, HEADINGS};

/// The one-step greedy baseline with the known model: the heading that gives the lowest
/// J(t+2) (followers answer a leader's move a tick later), other leaders assumed to stand still.
#[derive(Debug, Clone)]
pub struct OneStep {
    p: HerdingParams,
    last: [f64; HEADINGS],
}

impl OneStep {
    /// The baseline for the world `p`.
    pub fn new(p: HerdingParams) -> Self {
        Self { p, last: [0.0; HEADINGS] }
    }
}

/// Followers after one tick of the known model with the leaders at `leaders`.
fn followers_after(followers: &[Vec2], leaders: &[Vec2], p: &HerdingParams, out: &mut Vec<Vec2>) {
    out.clear();
    out.extend(followers.iter().map(|&f| model::advance(f, model::follower_velocity(f, leaders, p), p)));
}

impl Policy for OneStep {
    fn name(&self) -> String {
        "one-step".into()
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        let p = &self.p;
        let mut f1 = vec![];
        followers_after(&s.followers, &s.leaders, p, &mut f1);
        let mut leaders = s.leaders.clone();
        let mut f2 = vec![];
        let mut j = [0.0; HEADINGS];
        for (k, jk) in j.iter_mut().enumerate() {
            leaders[leader] = model::candidate(s.leaders[leader], k, p);
            followers_after(&f1, &leaders, p, &mut f2);
            *jk = model::mean_cost(&f2, p.anchor);
        }
        self.last = j.map(|v| -v);
        argmin(&j)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

/// "Drive": head for the point `offset` metres behind the followers' centre of mass, on the
/// far side from the anchor; once within two steps of it, head towards the anchor.
#[derive(Debug, Clone)]
pub struct Drive {
    p: HerdingParams,
    /// Distance behind the centre of mass, metres.
    pub offset: f64,
}

impl Drive {
    /// The baseline standing just inside delta behind the flock (offset delta - 0.05 m): the
    /// followers flee radially at their capped speed, so the further behind the leader stands,
    /// the more parallel to the anchor they run (measured: 1.45 m herds 10x better than 0.3 m).
    pub fn new(p: HerdingParams) -> Self {
        Self { offset: p.delta - 0.05, p }
    }
}

/// The heading whose direction is closest to `d` (largest dot product; ties to the lowest).
pub fn heading_towards(d: Vec2) -> usize {
    let dots: Vec<f64> = (0..HEADINGS)
        .map(|k| {
            let h = model::heading_dir(k);
            h[0] * d[0] + h[1] * d[1]
        })
        .collect();
    argmax(&dots)
}

impl Policy for Drive {
    fn name(&self) -> String {
        "drive".into()
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        let n = s.followers.len() as f64;
        let c = s.followers.iter().fold([0.0, 0.0], |a, f| [a[0] + f[0] / n, a[1] + f[1] / n]);
        let a = self.p.anchor;
        let away = [c[0] - a[0], c[1] - a[1]];
        let norm = (away[0] * away[0] + away[1] * away[1]).sqrt().max(1e-12);
        let target = [c[0] + self.offset * away[0] / norm, c[1] + self.offset * away[1] / norm];
        let l = s.leaders[leader];
        let to_target = [target[0] - l[0], target[1] - l[1]];
        // Within two steps of the driving point the leader pushes towards the anchor; the
        // margin keeps it from turning back every other tick as the flock moves off.
        if (to_target[0].powi(2) + to_target[1].powi(2)).sqrt() <= 2.0 * self.p.leader_speed * self.p.dt {
            heading_towards([-away[0], -away[1]])
        } else {
            heading_towards(to_target)
        }
    }
}

/// A planner with the known model: exhaustive search over `depth` macro-steps, each holding one
/// of the 8 headings for `hold` ticks, scoring J one tick after the sequence (followers lag a
/// tick); the first heading of the best sequence is taken. Other leaders are assumed to stand
/// still. An estimate of what is achievable, not a learned policy.
#[derive(Debug, Clone)]
pub struct Planner {
    p: HerdingParams,
    /// Macro-steps searched (8^depth sequences).
    pub depth: usize,
    /// Ticks each macro-step holds its heading.
    pub hold: usize,
    last: [f64; HEADINGS],
}

impl Planner {
    /// A planner of `depth` macro-steps of `hold` ticks each.
    pub fn new(p: HerdingParams, depth: usize, hold: usize) -> Self {
        Self { p, depth: depth.max(1), hold: hold.max(1), last: [0.0; HEADINGS] }
    }

    fn search(&self, leaders: &mut Vec<Vec2>, followers: &[Vec2], leader: usize, level: usize) -> f64 {
        let p = &self.p;
        if level == self.depth {
            let mut f = vec![];
            followers_after(followers, leaders, p, &mut f);
            return model::mean_cost(&f, p.anchor);
        }
        let mut best = f64::INFINITY;
        let saved = leaders[leader];
        let mut f = followers.to_vec();
        let mut next = vec![];
        for k in 0..HEADINGS {
            leaders[leader] = saved;
            f.clear();
            f.extend_from_slice(followers);
            for _ in 0..self.hold {
                followers_after(&f, leaders, p, &mut next);
                std::mem::swap(&mut f, &mut next);
                leaders[leader] = model::candidate(leaders[leader], k, p);
            }
            best = best.min(self.search(leaders, &f, leader, level + 1));
        }
        leaders[leader] = saved;
        best
    }
}

impl Policy for Planner {
    fn name(&self) -> String {
        format!("plan(depth={},hold={})", self.depth, self.hold)
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        let p = &self.p;
        let mut j = [0.0; HEADINGS];
        let mut leaders = s.leaders.clone();
        let mut f = vec![];
        for (k, jk) in j.iter_mut().enumerate() {
            // the first tick of the first macro-step is the heading k decided now
            leaders.copy_from_slice(&s.leaders);
            f.clear();
            f.extend_from_slice(&s.followers);
            let mut next = vec![];
            for _ in 0..self.hold {
                followers_after(&f, &leaders, p, &mut next);
                std::mem::swap(&mut f, &mut next);
                leaders[leader] = model::candidate(leaders[leader], k, p);
            }
            *jk = self.search(&mut leaders, &f, leader, 1);
        }
        self.last = j.map(|v| -v);
        argmin(&j)
    }
    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

/// A coordinated hand-made baseline with full sight: the followers are sorted by their angle
/// around the anchor and cut into as many contiguous groups (of sizes as equal as can be) as
/// there are leaders; the leaders, sorted by their own angle around the anchor, take the groups
/// in the same order, and each drives its group as [`Drive`] drives the whole flock.
#[derive(Debug, Clone)]
pub struct Split {
    drive: Drive,
    p: HerdingParams,
}

impl Split {
    /// The baseline for the world `p`.
    pub fn new(p: HerdingParams) -> Self {
        Self { drive: Drive::new(p.clone()), p }
    }

    /// The followers (indices) of leader `leader`'s group in `s`.
    pub fn group(&self, s: &ArenaState, leader: usize) -> Vec<usize> {
        let a = self.p.anchor;
        let angle = |q: Vec2| (q[1] - a[1]).atan2(q[0] - a[0]);
        let mut fs: Vec<usize> = (0..s.followers.len()).collect();
        fs.sort_by(|&i, &j| angle(s.followers[i]).total_cmp(&angle(s.followers[j])).then(i.cmp(&j)));
        let mut ls: Vec<usize> = (0..s.leaders.len()).collect();
        ls.sort_by(|&i, &j| angle(s.leaders[i]).total_cmp(&angle(s.leaders[j])).then(i.cmp(&j)));
        let rank = ls.iter().position(|&i| i == leader).unwrap_or(0);
        let (nf, nl) = (fs.len(), ls.len().max(1));
        let (from, to) = (rank * nf / nl, (rank + 1) * nf / nl);
        fs[from..to].to_vec()
    }
}

impl Policy for Split {
    fn name(&self) -> String {
        "split".into()
    }
    fn set_anchor(&mut self, anchor: Vec2) {
        self.p.anchor = anchor;
        self.drive.set_anchor(anchor);
    }
    fn heading(&mut self, s: &ArenaState, leader: usize, rng: &mut Rng) -> usize {
        let group = self.group(s, leader);
        if group.is_empty() {
            // more leaders than followers: this one drives the whole flock
            return self.drive.heading(s, leader, rng);
        }
        let mine = ArenaState { leaders: vec![s.leaders[leader]], followers: group.iter().map(|&i| s.followers[i]).collect() };
        self.drive.heading(&mine, 0, rng)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_step_picks_lowest_j_after_two_ticks() {
        let p = HerdingParams::default();
        let s = ArenaState { leaders: vec![[1.2, 0.8]], followers: vec![[0.8, 0.6]] };
        let mut pol = OneStep::new(p.clone());
        let k = pol.heading(&s, 0, &mut Rng::new(0));
        // brute force
        let s1 = model::step(&s, &[0], &p); // any heading: followers at t+1 do not depend on it
        let mut best = (f64::INFINITY, 9);
        for h in 0..8 {
            let mut s1h = s1.clone();
            s1h.leaders[0] = model::candidate(s.leaders[0], h, &p);
            let s2 = model::step(&s1h, &[0], &p);
            let j = model::mean_cost(&s2.followers, p.anchor);
            if j < best.0 {
                best = (j, h);
            }
        }
        assert_eq!(k, best.1);
    }

    #[test]
    fn planner_of_depth_one_hold_one_is_one_step() {
        let p = HerdingParams::default();
        let mut rng = Rng::new(4);
        for _ in 0..50 {
            let s = ArenaState::random(&p, &mut rng);
            let a = OneStep::new(p.clone()).heading(&s, 0, &mut rng);
            let b = Planner::new(p.clone(), 1, 1).heading(&s, 0, &mut rng);
            assert_eq!(a, b);
        }
    }

    #[test]
    fn split_gives_every_follower_to_one_leader() {
        let p = HerdingParams { leaders: 3, followers: 10, ..Default::default() };
        let mut rng = Rng::new(2);
        let s = ArenaState::random(&p, &mut rng);
        let split = Split::new(p.clone());
        let mut all: Vec<usize> = (0..3).flat_map(|l| split.group(&s, l)).collect();
        all.sort();
        assert_eq!(all, (0..10).collect::<Vec<_>>());
        assert!((0..3).all(|l| (3..=4).contains(&split.group(&s, l).len())));
    }
}
