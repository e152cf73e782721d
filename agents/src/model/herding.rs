//! The herding model of docs/model.md: follower repulsion (eq. 7), leader headings (eq. 8), the wall
//! rule, cost, reward and lambda-step labels, and the choice of a heading by its value. Plain
//! data in, plain data out.
//!
//! ```
//! use agents::model::{step, ArenaState, HerdingParams};
//! let p = HerdingParams::default();
//! let s = ArenaState { leaders: vec![[2.0, 1.0]], followers: vec![[1.5, 1.0]] };
//! let next = step(&s, &[4], &p); // heading 4 = pi: the leader moves to -x
//! assert!((next.leaders[0][0] - 1.9).abs() < 1e-12);
//! assert!((next.followers[0][0] - 1.45).abs() < 1e-12); // pushed away at the cap, 0.05 m/s
//! ```

use super::params::{HerdingParams, Region};
use super::rng::Rng;
use serde::{Deserialize, Serialize};

/// A 2-D point or vector, metres or m/s.
pub type Vec2 = [f64; 2];

/// Number of leader headings: phi in {0, pi/4, ..., 7pi/4}.
pub const HEADINGS: usize = 8;

/// The positions of every agent of one arena at the start of a tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArenaState {
    /// Leader positions l_1..l_L.
    pub leaders: Vec<Vec2>,
    /// Follower positions f_1..f_F.
    pub followers: Vec<Vec2>,
}

impl ArenaState {
    /// Draws a start state: followers and leaders uniform in their start regions.
    pub fn random(p: &HerdingParams, rng: &mut Rng) -> Self {
        let draw = |r: &Region, rng: &mut Rng| [rng.range(r.min[0], r.max[0]), rng.range(r.min[1], r.max[1])];
        let followers = (0..p.followers).map(|_| draw(&p.follower_start, rng)).collect();
        let leaders = (0..p.leaders).map(|_| draw(&p.leader_start, rng)).collect();
        Self { leaders, followers }
    }

    /// The raw state [f1x, f1y, ..., fFx, fFy, l1x, l1y, ...] into `out`.
    pub fn write_input(&self, out: &mut Vec<f64>) {
        out.clear();
        for f in self.followers.iter().chain(self.leaders.iter()) {
            out.extend_from_slice(f);
        }
    }

    /// The state of a raw input as [`ArenaState::write_input`] writes it (`followers` followers,
    /// then `leaders` leaders, x and y), in f64 or the replay's f32; numbers after the leaders
    /// (a goal-conditioned input's anchor) are not part of it.
    pub fn from_input<T: Copy + Into<f64>>(raw: &[T], followers: usize, leaders: usize) -> Self {
        let point = |c: &[T]| [c[0].into(), c[1].into()];
        let (f, l) = raw.split_at(2 * followers);
        Self { followers: f.chunks_exact(2).map(point).collect(), leaders: l[..2 * leaders].chunks_exact(2).map(point).collect() }
    }

    /// The Q-network input of this state in the world `p` ([`HerdingParams::input_len`]
    /// numbers): the raw state, then the anchor when every episode draws its own.
    pub fn write_q_input(&self, p: &HerdingParams, out: &mut Vec<f64>) {
        self.write_input(out);
        if p.goal_conditioned() {
            out.extend_from_slice(&p.anchor);
        }
    }
}

/// Index of the largest value; ties go to the lowest index.
pub fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (k, &x) in v.iter().enumerate() {
        if x > v[best] {
            best = k;
        }
    }
    best
}

/// Index of the smallest value; ties go to the lowest index.
pub fn argmin(v: &[f64]) -> usize {
    let mut best = 0;
    for (k, &x) in v.iter().enumerate() {
        if x < v[best] {
            best = k;
        }
    }
    best
}

/// The length of `v`.
pub fn norm(v: Vec2) -> f64 {
    (v[0] * v[0] + v[1] * v[1]).sqrt()
}

/// The unit direction of heading `k` (phi = k pi / 4).
pub fn heading_dir(k: usize) -> Vec2 {
    // Exact values on the axes and diagonals so that the model is symmetric bit for bit.
    const D: f64 = std::f64::consts::FRAC_1_SQRT_2;
    const DIRS: [Vec2; HEADINGS] = [[1.0, 0.0], [D, D], [0.0, 1.0], [-D, D], [-1.0, 0.0], [-D, -D], [0.0, -1.0], [D, -D]];
    DIRS[k % HEADINGS]
}

/// The leader velocity of heading `k` (eq. 8 divided by dt): u_l (cos phi, sin phi).
pub fn leader_velocity(k: usize, p: &HerdingParams) -> Vec2 {
    let d = heading_dir(k);
    [p.leader_speed * d[0], p.leader_speed * d[1]]
}

/// Eq. 7 summed over every leader within delta, then capped at 0.5 u_l.
///
/// A leader exactly on top of the follower (distance 0) gives no direction and is skipped.
pub fn follower_velocity(f: Vec2, leaders: &[Vec2], p: &HerdingParams) -> Vec2 {
    let mut v = [0.0, 0.0];
    for l in leaders {
        let d = [f[0] - l[0], f[1] - l[1]];
        let d2 = d[0] * d[0] + d[1] * d[1];
        if d2 > 0.0 && d2 <= p.delta * p.delta {
            v[0] += d[0] / d2;
            v[1] += d[1] / d2;
        }
    }
    cap_speed(v, p.follower_speed_cap())
}

/// Scales `v` down to length `cap` when longer, keeping its direction.
pub fn cap_speed(v: Vec2, cap: f64) -> Vec2 {
    let n2 = v[0] * v[0] + v[1] * v[1];
    if n2 > cap * cap {
        let s = cap / n2.sqrt();
        [v[0] * s, v[1] * s]
    } else {
        v
    }
}

/// The wall rule: a velocity component that would carry `pos` across a wall within dt is zeroed.
pub fn wall_rule(pos: Vec2, v: Vec2, p: &HerdingParams) -> Vec2 {
    let limits = [p.width, p.height];
    let mut out = v;
    for a in 0..2 {
        let next = pos[a] + v[a] * p.dt;
        if next < 0.0 || next > limits[a] {
            out[a] = 0.0;
        }
    }
    out
}

/// Moves `pos` by `v` for one tick under the wall rule (the mapping Psi for one agent).
pub fn advance(pos: Vec2, v: Vec2, p: &HerdingParams) -> Vec2 {
    let v = wall_rule(pos, v, p);
    [pos[0] + v[0] * p.dt, pos[1] + v[1] * p.dt]
}

/// Where a leader at `l` would be after heading `k` for one tick: a_phi after the wall rule.
pub fn candidate(l: Vec2, k: usize, p: &HerdingParams) -> Vec2 {
    advance(l, leader_velocity(k, p), p)
}

/// Every agent's velocity for this tick, before the wall rule: leaders from their headings,
/// followers from eq. 7 on the leaders' positions at the start of the tick.
pub fn velocities(s: &ArenaState, headings: &[usize], p: &HerdingParams, leaders_v: &mut Vec<Vec2>, followers_v: &mut Vec<Vec2>) {
    leaders_v.clear();
    leaders_v.extend(headings.iter().map(|&k| leader_velocity(k, p)));
    followers_v.clear();
    followers_v.extend(s.followers.iter().map(|&f| follower_velocity(f, &s.leaders, p)));
}

/// One tick of the ideal model: every leader takes its heading, every follower flees the
/// leaders where they were at the start of the tick, walls stop what would cross them.
pub fn step(s: &ArenaState, headings: &[usize], p: &HerdingParams) -> ArenaState {
    assert_eq!(headings.len(), s.leaders.len(), "one heading per leader");
    let leaders = s.leaders.iter().zip(headings).map(|(&l, &k)| candidate(l, k, p)).collect();
    let followers = s.followers.iter().map(|&f| advance(f, follower_velocity(f, &s.leaders, p), p)).collect();
    ArenaState { leaders, followers }
}

/// C(f) = |f - f*|^2.
pub fn cost(f: Vec2, anchor: Vec2) -> f64 {
    let d = [f[0] - anchor[0], f[1] - anchor[1]];
    d[0] * d[0] + d[1] * d[1]
}

/// J = (1/F) sum_j C(f_j).
pub fn mean_cost(followers: &[Vec2], anchor: Vec2) -> f64 {
    followers.iter().map(|&f| cost(f, anchor)).sum::<f64>() / followers.len() as f64
}

/// R_t = J(t) - J(t+1).
pub fn reward(before: &ArenaState, after: &ArenaState, p: &HerdingParams) -> f64 {
    mean_cost(&before.followers, p.anchor) - mean_cost(&after.followers, p.anchor)
}

/// chi: the fraction of followers within r of the anchor.
pub fn herded_fraction(followers: &[Vec2], p: &HerdingParams) -> f64 {
    let r = p.herd_radius();
    let r2 = r * r;
    followers.iter().filter(|&&f| cost(f, p.anchor) <= r2).count() as f64 / followers.len() as f64
}

/// The lambda-step labels of one episode from its rewards R_0..R_{T-1}:
/// G_t = sum of R_k for k = t .. min(t + lambda, T) - 1.
pub fn lambda_labels(rewards: &[f64], lambda: usize) -> Vec<f64> {
    let t_end = rewards.len();
    (0..t_end).map(|t| rewards[t..(t + lambda).min(t_end)].iter().sum()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> HerdingParams {
        HerdingParams::default()
    }

    #[test]
    fn ties_go_to_the_lowest_index() {
        assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), 1);
        assert_eq!(argmin(&[2.0, 1.0, 5.0, 1.0]), 1);
        assert_eq!(argmax(&[0.0; 8]), 0);
    }

    fn close(a: Vec2, b: Vec2) -> bool {
        (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12
    }

    #[test]
    fn follower_outside_delta_stands_still() {
        let v = follower_velocity([0.5, 0.5], &[[2.1, 0.5]], &p());
        assert_eq!(v, [0.0, 0.0]);
    }

    #[test]
    fn follower_just_inside_delta_moves_by_eq7() {
        // distance 1.4: |v| = 1/1.4 = 0.714 > cap, so it is capped to 0.05 along +x... choose a
        // weak push instead: distance 1.5 exactly gives 1/1.5 = 0.667, still capped. Use a tiny cap-free
        // check with a larger cap.
        let mut q = p();
        q.follower_speed_factor = 100.0;
        let v = follower_velocity([0.5, 0.5], &[[1.9, 0.5]], &q);
        assert!(close(v, [-1.0 / 1.4, 0.0]), "{v:?}");
        let v = follower_velocity([0.5, 0.5], &[[2.0, 0.5]], &q); // exactly delta: inside (<=)
        assert!(close(v, [-1.0 / 1.5, 0.0]), "{v:?}");
    }

    #[test]
    fn follower_speed_is_capped_keeping_direction() {
        let v = follower_velocity([1.0, 1.0], &[[1.3, 1.4]], &p());
        // direction (-0.3, -0.4)/0.5 = (-0.6, -0.8), capped to 0.05
        assert!(close(v, [-0.03, -0.04]), "{v:?}");
    }

    #[test]
    fn two_leaders_sum_their_pushes() {
        let mut q = p();
        q.follower_speed_factor = 100.0;
        // leaders at distance 1 left and 1.25 below
        let v = follower_velocity([1.5, 1.5], &[[0.5, 1.5], [1.5, 0.25]], &q);
        assert!(close(v, [1.0, 1.0 / 1.25]), "{v:?}");
        // symmetric leaders cancel
        let v = follower_velocity([1.5, 1.0], &[[1.0, 1.0], [2.0, 1.0]], &q);
        assert!(close(v, [0.0, 0.0]), "{v:?}");
    }

    #[test]
    fn each_wall_stops_the_crossing_component_only() {
        let q = p();
        // left wall: x would go negative, y keeps going
        assert!(close(advance([0.05, 1.0], [-0.07, 0.07], &q), [0.05, 1.07]));
        // right wall
        assert!(close(advance([2.95, 1.0], [0.07, -0.07], &q), [2.95, 0.93]));
        // bottom wall
        assert!(close(advance([1.0, 0.02], [0.07, -0.07], &q), [1.07, 0.02]));
        // top wall
        assert!(close(advance([1.0, 1.99], [-0.07, 0.07], &q), [0.93, 1.99]));
        // landing exactly on the wall is allowed
        assert!(close(advance([0.1, 1.0], [-0.1, 0.0], &q), [0.0, 1.0]));
    }

    #[test]
    fn corner_stops_both_components() {
        let q = p();
        assert!(close(candidate([0.03, 0.03], 5, &q), [0.03, 0.03]));
        assert!(close(candidate([2.99, 1.99], 1, &q), [2.99, 1.99]));
        // along the diagonal away from the corner both move
        let c = candidate([0.03, 0.03], 1, &q);
        assert!(c[0] > 0.03 && c[1] > 0.03);
    }

    #[test]
    fn leader_headings_follow_eq8() {
        let q = p();
        for k in 0..HEADINGS {
            let phi = k as f64 * std::f64::consts::FRAC_PI_4;
            let v = leader_velocity(k, &q);
            assert!((v[0] - 0.1 * phi.cos()).abs() < 1e-15 && (v[1] - 0.1 * phi.sin()).abs() < 1e-15);
        }
    }

    #[test]
    fn followers_react_to_leader_positions_at_start_of_tick() {
        let q = p();
        let s = ArenaState { leaders: vec![[1.0, 1.0]], followers: vec![[1.0, 1.5]] };
        // the leader moves up towards the follower; the follower still flees from (1, 1)
        let n = step(&s, &[2], &q);
        assert!(close(n.leaders[0], [1.0, 1.1]));
        assert!(close(n.followers[0], [1.0, 1.55]));
    }

    #[test]
    fn reward_telescopes_to_j_difference() {
        let q = p();
        let mut rng = Rng::new(3);
        let mut s = ArenaState::random(&q, &mut rng);
        let mut js = vec![mean_cost(&s.followers, q.anchor)];
        let mut rewards = vec![];
        for t in 0..30 {
            let n = step(&s, &[t % 8], &q);
            rewards.push(reward(&s, &n, &q));
            js.push(mean_cost(&n.followers, q.anchor));
            s = n;
        }
        let labels = lambda_labels(&rewards, q.lambda);
        for t in 0..30 {
            let end = (t + q.lambda).min(30);
            assert!((labels[t] - (js[t] - js[end])).abs() < 1e-12, "t={t}");
        }
    }

    #[test]
    fn labels_at_the_end_of_an_episode_are_truncated() {
        let rewards: Vec<f64> = (1..=12).map(|k| k as f64).collect();
        let g = lambda_labels(&rewards, 10);
        assert_eq!(g[0], (1..=10).sum::<i32>() as f64);
        assert_eq!(g[2], (3..=12).sum::<i32>() as f64);
        assert_eq!(g[5], (6..=12).sum::<i32>() as f64);
        assert_eq!(g[11], 12.0);
        assert_eq!(g.len(), 12);
    }

    #[test]
    fn cost_and_chi() {
        let q = p();
        assert_eq!(cost([0.3, 0.4], q.anchor), 0.25);
        let fs = [[0.3, 0.4], [0.1, 0.1], [1.0, 1.0], [0.5, 0.0]];
        assert_eq!(herded_fraction(&fs, &q), 0.75);
        assert!((mean_cost(&fs, q.anchor) - (0.25 + 0.02 + 2.0 + 0.25) / 4.0).abs() < 1e-15);
    }

    #[test]
    fn random_start_lies_in_the_start_regions() {
        let q = p();
        let mut rng = Rng::new(11);
        for _ in 0..200 {
            let s = ArenaState::random(&q, &mut rng);
            assert!(s.followers.iter().all(|&f| q.follower_start.contains(f)));
            assert!(s.leaders.iter().all(|&l| q.leader_start.contains(l)));
        }
    }
}
