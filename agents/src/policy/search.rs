//! A search upper bound for the herding task: a receding-horizon beam search with the known model
//! ([`SearchBound`]), to tell "cannot be learned" from "cannot be done" for an anchor anywhere in
//! the arena. It is a measurement tool, not a leader policy to deploy: it reads the whole state
//! and steps the model itself.
//!
//! A macro-step holds one of the 8 headings for `hold` ticks. From the state of a decision the
//! search keeps a beam of `width` heading sequences, extends each by the 8 macro-steps, scores
//! every extension with [`Score`] and keeps the best `width` (at most one per cell of `cell`
//! metres of the leader's position, so that the beam does not fill with near copies), `depth`
//! macro-steps deep. The best sequence is then followed for `replan` ticks (2 by default) while
//! the world does what the model predicted (a point world does, bit for bit); at the next search
//! the rest of that sequence, extended to the full length by `replan` ticks of one heading,
//! competes with the new beam, so a plan that was found is never lost to the beam's pruning.
//! A sequence's value is its last score plus a small weight (`Score::path`) times its earlier
//! ones: without it a plan whose followers stand still until the leader gets to them is worth
//! as much started now as started later, and the bound put it off from search to search.
//!
//! With `wait` set the search also has a ninth macro-step, the leader standing still ([`WAIT`]),
//! to measure whether a leader allowed to wait could herd better (the paper's suggestion). No
//! world takes that move: [`SearchBound::next_move`] gives it and [`step_move`] plays it in the
//! ideal model (`cargo run --release -p agents --example wait_bound`).
//!
//! The choices are a function of the states of the episode so far (the `rng` is never used): the same
//! start in the same world gives the same headings. `swarm eval --policy search` measures it on
//! the held-out starts (`search:WIDTHxDEPTHxHOLD` for other settings); its cost per decision is
//! the `s_per_decision` column of `bench-results/anchors-anywhere-search.csv`.
//!
//! ```
//! use agents::eval::{evaluate, EvalConfig};
//! use agents::policy::SearchBound;
//! use agents::model::HerdingParams;
//! let p = HerdingParams::default();
//! let mut bound = SearchBound::new(p.clone());
//! let r = evaluate(&p, &mut bound, &EvalConfig { episodes: 2, horizon: 100, seed: 0 });
//! assert_eq!(r.episodes, 2);
//! ```

use super::rule::Policy;
use crate::model::{self, ArenaState, HerdingParams, Rng, Vec2, HEADINGS};

/// The ninth move of a search with `wait`: the leader stands still for the tick.
pub const WAIT: usize = HEADINGS;

/// One tick of the ideal model in which leader 0 takes `k`, one of the 8 headings or [`WAIT`]
/// (one leader: a search with `wait` searches one).
pub fn step_move(s: &ArenaState, k: usize, p: &HerdingParams) -> ArenaState {
    if k != WAIT {
        return model::step(s, &[k], p);
    }
    let followers = s.followers.iter().map(|&f| model::advance(f, model::follower_velocity(f, &s.leaders, p), p)).collect();
    ArenaState { leaders: s.leaders.clone(), followers }
}

/// How a node of the search is scored (lower is better): after its last tick and one more tick
/// of the followers (they answer the leader's last move a tick later), with d_j the distance
/// of follower j to the anchor and r the success radius,
///
/// `unherded * [some d_j > r] + outside * #{d_j > r} + max_d2 * max d_j^2 + mean_d2 * mean d_j^2
///  + excess * sum max(0, d_j - r)^2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// Weight of there being a follower outside r (the episode not a success).
    pub unherded: f64,
    /// Weight of the number of followers outside r.
    pub outside: f64,
    /// Weight of the largest squared distance.
    pub max_d2: f64,
    /// Weight of the mean squared distance (J).
    pub mean_d2: f64,
    /// Weight of the summed squared distance outside r.
    pub excess: f64,
    /// Weight of the scores of the earlier macro-steps of a sequence in its value (the value of a
    /// sequence is its last score plus `path` times the sum of the others): what is reached
    /// sooner is worth more, so a plan is not put off from one decision to the next.
    pub path: f64,
}

impl Default for Score {
    fn default() -> Self {
        Self { unherded: 1.0, outside: 0.2, max_d2: 0.0, mean_d2: 1.0, excess: 10.0, path: 0.001 }
    }
}

impl Score {
    /// The score of `followers` with the leaders at `leaders`, one follower tick later.
    fn of(&self, followers: &[Vec2], leaders: &[Vec2], p: &HerdingParams) -> f64 {
        let r = p.herd_radius();
        let (mut out, mut max, mut sum, mut excess) = (0.0, 0.0_f64, 0.0, 0.0);
        for &f in followers {
            let f = model::advance(f, model::follower_velocity(f, leaders, p), p);
            let d2 = model::cost(f, p.anchor);
            if d2 > r * r {
                out += 1.0;
                let e = d2.sqrt() - r;
                excess += e * e;
            }
            max = max.max(d2);
            sum += d2;
        }
        let unherded = if out > 0.0 { self.unherded } else { 0.0 };
        unherded + self.outside * out + self.max_d2 * max + self.mean_d2 * sum / followers.len() as f64 + self.excess * excess
    }
}

/// The beam search bound (see the module doc). Leader `leader` is searched; any other leader is
/// assumed to stand still (the bound is meant for one leader).
#[derive(Debug, Clone)]
pub struct SearchBound {
    p: HerdingParams,
    /// Sequences kept at every depth.
    pub width: usize,
    /// Macro-steps per sequence.
    pub depth: usize,
    /// Ticks each macro-step holds its heading.
    pub hold: usize,
    /// Side of the cells of the leader's position of which the beam keeps one sequence each,
    /// metres (0: no such pruning).
    pub cell: f64,
    /// The score of a node.
    pub score: Score,
    /// Ticks of a plan taken before the next search (1..=depth * hold; 2 by default).
    pub replan: usize,
    /// Also search a ninth macro-step, standing still ([`WAIT`]; false by default). Its plans
    /// are played with [`SearchBound::next_move`], not as a [`Policy`].
    pub wait: bool,
    /// The best plan of the last search, tick by tick, and how many of its ticks were taken.
    plan: Vec<usize>,
    taken: usize,
    /// The state the plan expects at the next decision.
    expect: Option<ArenaState>,
    last: [f64; HEADINGS],
    searches: usize,
}

/// One level of the beam: per node its leader position, followers (flat, F per node), parent
/// index in the level above, macro-step heading, the sum of its scores along the way and its
/// value (its score plus `path` times the sum of its ancestors' scores).
#[derive(Debug, Clone, Default)]
struct Level {
    leader: Vec<Vec2>,
    followers: Vec<Vec2>,
    parent: Vec<u32>,
    heading: Vec<u8>,
    sum: Vec<f64>,
    value: Vec<f64>,
}

impl Level {
    fn clear(&mut self) {
        self.leader.clear();
        self.followers.clear();
        self.parent.clear();
        self.heading.clear();
        self.sum.clear();
        self.value.clear();
    }
    fn len(&self) -> usize {
        self.leader.len()
    }
}

impl SearchBound {
    /// The default settings (width 64, depth 8, hold 5, cells of 5 cm, a search every 2 ticks)
    /// on the world `p`.
    pub fn new(p: HerdingParams) -> Self {
        Self::with(p, 64, 8, 5)
    }

    /// A beam of `width` sequences of `depth` macro-steps of `hold` ticks (each at least 1).
    pub fn with(p: HerdingParams, width: usize, depth: usize, hold: usize) -> Self {
        Self {
            p,
            width: width.max(1),
            depth: depth.max(1),
            hold: hold.max(1),
            cell: 0.05,
            score: Score::default(),
            replan: 2,
            wait: false,
            plan: vec![],
            taken: 0,
            expect: None,
            last: [0.0; HEADINGS],
            searches: 0,
        }
    }

    /// Searches run so far (each decision that did not follow a cached plan).
    pub fn searches(&self) -> usize {
        self.searches
    }

    /// The macro-steps searched: the 8 headings, and [`WAIT`] with `wait`.
    fn moves(&self) -> usize {
        HEADINGS + usize::from(self.wait)
    }

    /// Where the leader at `l` is after move `k` (a heading or [`WAIT`]) for one tick.
    fn moved(&self, l: Vec2, k: usize) -> Vec2 {
        if k == WAIT {
            l
        } else {
            model::candidate(l, k, &self.p)
        }
    }

    /// Holds heading `k` for `hold` ticks from leader position `l` and `followers` (moved in
    /// place), the other leaders standing at `leaders`; returns the leader's position.
    fn hold_heading(&self, mut l: Vec2, k: usize, followers: &mut [Vec2], leaders: &mut [Vec2], leader: usize) -> Vec2 {
        let p = &self.p;
        for _ in 0..self.hold {
            leaders[leader] = l;
            for f in followers.iter_mut() {
                *f = model::advance(*f, model::follower_velocity(*f, leaders, p), p);
            }
            l = self.moved(l, k);
        }
        leaders[leader] = l;
        l
    }

    /// The value of the ticks `ticks` (a heading each) from `s`, scored as the search scores
    /// its sequences: every `hold` ticks.
    fn rollout(&self, s: &ArenaState, leader: usize, ticks: &[usize]) -> f64 {
        let p = &self.p;
        let mut leaders = s.leaders.clone();
        let mut followers = s.followers.clone();
        let (mut sum, mut last) = (0.0, 0.0);
        for (i, &k) in ticks.iter().enumerate() {
            for f in followers.iter_mut() {
                *f = model::advance(*f, model::follower_velocity(*f, &leaders, p), p);
            }
            leaders[leader] = self.moved(leaders[leader], k);
            if (i + 1) % self.hold == 0 || i + 1 == ticks.len() {
                sum += last;
                last = self.score.of(&followers, &leaders, p);
            }
        }
        last + self.score.path * sum
    }

    /// The beam search from `s`: the best sequence found, its value, and per first heading the
    /// best value of a full sequence starting with it (infinite when the beam lost them all;
    /// the last entry is [`WAIT`]'s).
    fn search(&self, s: &ArenaState, leader: usize) -> (Vec<usize>, f64, [f64; HEADINGS + 1]) {
        let nf = s.followers.len();
        let mut leaders = s.leaders.clone();
        let mut levels: Vec<Level> = Vec::with_capacity(self.depth + 1);
        let root = Level {
            leader: vec![s.leaders[leader]],
            followers: s.followers.clone(),
            parent: vec![0],
            heading: vec![0],
            sum: vec![0.0],
            value: vec![0.0],
        };
        levels.push(root);
        let mut cand = Level::default();
        let mut order: Vec<usize> = vec![];
        let mut seen: std::collections::HashSet<(i64, i64)> = Default::default();
        for _ in 0..self.depth {
            let above = levels.last().expect("the root level");
            cand.clear();
            for i in 0..above.len() {
                for k in 0..self.moves() {
                    let at = cand.followers.len();
                    cand.followers.extend_from_slice(&above.followers[i * nf..(i + 1) * nf]);
                    let l = self.hold_heading(above.leader[i], k, &mut cand.followers[at..], &mut leaders, leader);
                    let score = self.score.of(&cand.followers[at..], &leaders, &self.p);
                    cand.value.push(score + self.score.path * above.sum[i]);
                    cand.sum.push(above.sum[i] + score);
                    cand.leader.push(l);
                    cand.parent.push(i as u32);
                    cand.heading.push(k as u8);
                }
            }
            order.clear();
            order.extend(0..cand.len());
            order.sort_by(|&a, &b| cand.value[a].total_cmp(&cand.value[b]).then(a.cmp(&b)));
            let mut next = Level::default();
            seen.clear();
            for &c in &order {
                if next.len() == self.width {
                    break;
                }
                if self.cell > 0.0 {
                    let l = cand.leader[c];
                    if !seen.insert(((l[0] / self.cell).floor() as i64, (l[1] / self.cell).floor() as i64)) {
                        continue;
                    }
                }
                next.leader.push(cand.leader[c]);
                next.followers.extend_from_slice(&cand.followers[c * nf..(c + 1) * nf]);
                next.parent.push(cand.parent[c]);
                next.heading.push(cand.heading[c]);
                next.sum.push(cand.sum[c]);
                next.value.push(cand.value[c]);
            }
            levels.push(next);
        }
        // the leaves are sorted by value: the first is the best
        let leaves = levels.last().expect("a leaf level");
        let mut per_first = [f64::INFINITY; HEADINGS + 1];
        let mut best_seq = vec![];
        for n in 0..leaves.len() {
            let mut seq = Vec::with_capacity(self.depth);
            let mut i = n;
            for lv in levels[1..].iter().rev() {
                seq.push(lv.heading[i] as usize);
                i = lv.parent[i] as usize;
            }
            seq.reverse();
            let first = seq[0];
            per_first[first] = per_first[first].min(leaves.value[n]);
            if n == 0 {
                best_seq = seq;
            }
        }
        (best_seq, leaves.value[0], per_first)
    }
}

impl Policy for SearchBound {
    fn name(&self) -> String {
        format!("search:{}x{}x{}", self.width, self.depth, self.hold)
    }

    fn set_anchor(&mut self, anchor: Vec2) {
        if anchor != self.p.anchor {
            self.p = self.p.with_anchor(anchor);
            self.plan.clear();
            self.expect = None;
        }
    }

    fn heading(&mut self, s: &ArenaState, leader: usize, _rng: &mut Rng) -> usize {
        assert!(!self.wait, "a search with `wait` plays its waits through next_move, not as a policy");
        self.next_move(s, leader)
    }

    fn last_values(&self) -> Option<[f64; HEADINGS]> {
        Some(self.last)
    }
}

impl SearchBound {
    /// The next move of leader `leader` in `s`: one of the 8 headings, or [`WAIT`] when `wait`
    /// is set ([`step_move`] plays it). [`Policy::heading`] is this without `wait`.
    pub fn next_move(&mut self, s: &ArenaState, leader: usize) -> usize {
        (self.width, self.depth, self.hold) = (self.width.max(1), self.depth.max(1), self.hold.max(1));
        let alone = s.leaders.len() == 1;
        let on_plan = alone && !self.plan.is_empty() && self.expect.as_ref() == Some(s);
        let replan = self.replan.clamp(1, self.depth * self.hold);
        if !(on_plan && self.taken < replan) {
            let (seq, best, per_first) = self.search(s, leader);
            self.searches += 1;
            let mut plan: Vec<usize> = seq.iter().flat_map(|&k| std::iter::repeat_n(k, self.hold)).collect();
            let mut best = best;
            if on_plan {
                // the rest of the last plan, extended to the same length by `replan` ticks of
                // one heading, competes with the new search
                for k in 0..self.moves() {
                    let mut t = self.plan[self.taken..].to_vec();
                    t.resize(plan.len(), k);
                    let v = self.rollout(s, leader, &t);
                    if v < best {
                        (plan, best) = (t, v);
                    }
                }
            }
            for (last, v) in self.last.iter_mut().zip(per_first) {
                *last = -v;
            }
            if plan[0] < HEADINGS {
                self.last[plan[0]] = self.last[plan[0]].max(-best);
            }
            self.plan = plan;
            self.taken = 0;
        }
        let k = self.plan[self.taken];
        self.taken += 1;
        self.expect = alone.then(|| step_move(s, k, &self.p));
        k
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Stream;

    /// A start of the held-out stream (the evaluation room's `eval_start`, which this room may
    /// not import), for fixed anchors.
    fn eval_start(p: &HerdingParams, seed: u64, episode: u64) -> ArenaState {
        ArenaState::random(p, &mut Rng::derive(Stream::EvalInit, seed, episode, 0))
    }

    /// The headings of one episode of `horizon` ticks from `start`, the bound given `Rng::new(seed)`.
    fn headings_rng(p: &HerdingParams, bound: &mut SearchBound, start: &ArenaState, horizon: usize, seed: u64) -> Vec<usize> {
        let mut s = start.clone();
        let mut rng = Rng::new(seed);
        (0..horizon)
            .map(|_| {
                let k = bound.heading(&s, 0, &mut rng);
                s = model::step(&s, &[k], p);
                k
            })
            .collect()
    }

    /// The headings of one episode of `horizon` ticks from `start`.
    fn headings(p: &HerdingParams, bound: &mut SearchBound, start: &ArenaState, horizon: usize) -> Vec<usize> {
        headings_rng(p, bound, start, horizon, 0)
    }

    /// A tight flock of five around `c`.
    fn flock(c: Vec2) -> Vec<Vec2> {
        [[0.0, 0.0], [0.05, 0.05], [-0.05, 0.0], [0.0, -0.05], [0.05, -0.05]].iter().map(|d| [c[0] + d[0], c[1] + d[1]]).collect()
    }

    /// The centre of `fs`.
    fn centre(fs: &[Vec2]) -> Vec2 {
        let n = fs.len() as f64;
        fs.iter().fold([0.0, 0.0], |a, f| [a[0] + f[0] / n, a[1] + f[1] / n])
    }

    /// The cosine of the angle between `a` and `b`.
    fn cos(a: Vec2, b: Vec2) -> f64 {
        (a[0] * b[0] + a[1] * b[1]) / (model::norm(a) * model::norm(b))
    }

    #[test]
    fn right_behind_a_flock_the_first_heading_drives_it_to_the_anchor() {
        // the leader 0.3 m behind a tight flock on the far side from the anchor, for anchors in a
        // corner, on a wall and in the middle of the arena: held for a macro-step, the bound's
        // first heading sends the flock straight at the anchor
        for anchor in [[0.0, 0.0], [1.5, 0.0], [0.0, 1.0], [3.0, 2.0], [2.5, 0.4]] {
            let p = HerdingParams { anchor, ..Default::default() };
            let c = [1.5, 1.2];
            let away = [c[0] - anchor[0], c[1] - anchor[1]];
            let n = model::norm(away);
            let s = ArenaState { leaders: vec![[c[0] + 0.3 * away[0] / n, c[1] + 0.3 * away[1] / n]], followers: flock(c) };
            let mut bound = SearchBound::new(p.clone());
            let k = bound.heading(&s, 0, &mut Rng::new(0));
            let mut t = s.clone();
            for _ in 0..bound.hold + 1 {
                t = model::step(&t, &[k], &p);
            }
            let moved = [centre(&t.followers)[0] - c[0], centre(&t.followers)[1] - c[1]];
            assert!(cos(moved, [-away[0], -away[1]]) > 0.95, "anchor {anchor:?}: heading {k} moves the flock by {moved:?}");
            assert!(model::mean_cost(&t.followers, anchor) < model::mean_cost(&s.followers, anchor) - 0.01, "anchor {anchor:?}");
        }
    }

    #[test]
    fn ahead_of_a_flock_the_leader_goes_round_it_rather_than_push_it_away() {
        // the leader between the flock and the anchor pushes the flock away from the anchor by
        // standing there; within 40 ticks the bound has gone round and brought the flock closer
        // than it started, the leader now on the far side
        let p = HerdingParams::default();
        let s = ArenaState { leaders: vec![[1.2, 0.9]], followers: flock([1.5, 1.2]) };
        let mut bound = SearchBound::new(p.clone());
        let mut t = s.clone();
        for k in headings(&p, &mut bound, &s, 40) {
            t = model::step(&t, &[k], &p);
        }
        let c = centre(&t.followers);
        assert!(model::mean_cost(&t.followers, p.anchor) < model::mean_cost(&s.followers, p.anchor), "{t:?}");
        assert!(cos([t.leaders[0][0] - c[0], t.leaders[0][1] - c[1]], c) > 0.5, "{t:?}");
    }

    #[test]
    fn the_search_values_its_best_sequence_as_a_rollout_of_it_does() {
        let p = HerdingParams { anchor: [0.0, 1.0], ..Default::default() };
        let mut bound = SearchBound::with(p.clone(), 16, 5, 3);
        // with the ninth move too: its sequences may wait, and their rollouts stand still
        let mut waited = false;
        for (e, wait) in (0..10).map(|e| (e % 5, e >= 5)) {
            bound.wait = wait;
            let s = eval_start(&p, 0, e);
            let (seq, value, per_first) = bound.search(&s, 0);
            let ticks: Vec<usize> = seq.iter().flat_map(|&k| std::iter::repeat_n(k, 3)).collect();
            assert_eq!(seq.len(), 5);
            waited |= seq.contains(&WAIT);
            assert_eq!(bound.rollout(&s, 0, &ticks), value);
            assert_eq!(per_first[seq[0]], value);
            assert!(per_first.iter().all(|&v| v >= value));
            assert!(wait || per_first[WAIT].is_infinite(), "no wait searched without `wait`");
        }
        assert!(waited, "some best sequence waits");
    }

    #[test]
    fn a_wait_keeps_the_leader_where_it_is_and_the_followers_flee_as_ever() {
        let p = HerdingParams::default();
        let s = eval_start(&p, 0, 3);
        let waited = step_move(&s, WAIT, &p);
        let moved = step_move(&s, 2, &p);
        assert_eq!(waited.leaders, s.leaders);
        assert_eq!(waited.followers, model::step(&s, &[2], &p).followers);
        assert_eq!(moved, model::step(&s, &[2], &p));
        assert_ne!(moved.leaders, s.leaders);
    }

    #[test]
    fn an_easy_start_is_herded_within_the_horizon() {
        // the flock near the anchor, the leader behind it on the far side
        let p = HerdingParams::default();
        let start = ArenaState { leaders: vec![[1.6, 1.3]], followers: vec![[0.6, 0.5], [0.7, 0.6], [0.5, 0.7], [0.8, 0.4], [0.6, 0.8]] };
        let mut bound = SearchBound::new(p.clone());
        let mut s = start.clone();
        let mut first = None;
        for (t, k) in headings(&p, &mut bound, &start, 100).into_iter().enumerate() {
            s = model::step(&s, &[k], &p);
            if first.is_none() && model::herded_fraction(&s.followers, &p) == 1.0 {
                first = Some(t + 1);
            }
        }
        assert_eq!(model::herded_fraction(&s.followers, &p), 1.0, "{s:?}");
        assert!(first.is_some_and(|t| t <= 60), "{first:?}");
    }

    #[test]
    fn the_same_start_gives_the_same_headings() {
        let p = HerdingParams { anchor: [1.5, 0.0], ..Default::default() };
        let start = eval_start(&p, 0, 3);
        let a = headings(&p, &mut SearchBound::with(p.clone(), 16, 4, 4), &start, 60);
        let b = headings_rng(&p, &mut SearchBound::with(p.clone(), 16, 4, 4), &start, 60, 7);
        assert_eq!(a, b, "another rng, other headings");
        // and a bound that played another episode first plays this one the same way
        let mut used = SearchBound::with(p.clone(), 16, 4, 4);
        headings(&p, &mut used, &eval_start(&p, 0, 4), 30);
        assert_eq!(headings(&p, &mut used, &start, 60), a);
    }

    #[test]
    fn a_bound_told_another_anchor_plays_as_one_built_for_it() {
        let corner = HerdingParams::default();
        let there = corner.with_anchor([1.5, 0.0]);
        let start = eval_start(&there, 0, 2);
        let mut moved = SearchBound::with(corner.clone(), 16, 4, 4);
        headings(&corner, &mut moved, &eval_start(&corner, 0, 1), 20);
        moved.set_anchor(there.anchor);
        let want = headings(&there, &mut SearchBound::with(there.clone(), 16, 4, 4), &start, 60);
        assert_eq!(headings(&there, &mut moved, &start, 60), want);
        // and it does herd to the new anchor, not the old one
        let unmoved = headings(&there, &mut SearchBound::with(corner.clone(), 16, 4, 4), &start, 60);
        assert_ne!(unmoved, want);
    }
}
