//! The constants of the herding model (docs/model.md), in one place ([`HerdingParams`]), and the check every
//! parameter set runs ([`InvalidParam`]).
//!
//! Every number of the herding model (docs/model.md) is a field here with the model's value as its default;
//! scenario files (TOML) override them field by field and [`HerdingParams::validate`] names the
//! first bad field and value.
//!
//! ```
//! let p = agents::model::HerdingParams::default();
//! assert_eq!(p.followers, 5);
//! assert!((p.follower_speed_cap() - 0.05).abs() < 1e-12);
//! p.validate().unwrap();
//! ```

use super::herding::Vec2;
use super::rng::{Rng, Stream};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::fmt;

/// An axis-aligned rectangle `[min.x, max.x] x [min.y, max.y]` in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// Lower-left corner.
    pub min: [f64; 2],
    /// Upper-right corner.
    pub max: [f64; 2],
}

impl Region {
    /// True when `p` lies inside the closed rectangle.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }
}

/// How the success radius r follows the number of followers F.
///
/// Twenty discs of 0.055 m cannot all lie within 0.5 m of a corner (no packing holds their
/// centres closer than 0.462 m): a team's task needs a radius that grows with its flock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RadiusRule {
    /// r = `success_radius` whatever F is: the paper's criterion.
    #[default]
    Fixed,
    /// r = `success_radius` x sqrt(F / 5): the paper's density of five followers in a quarter
    /// disc of 0.5 m, kept for any F (0.707 m for 10 followers, 0.866 m for 15, 1 m for 20).
    Density,
}

/// Where a leader starts relative to the anchor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeaderStartRule {
    /// In `leader_start`, wherever the anchor is.
    #[default]
    Fixed,
    /// In a rectangle of `leader_start`'s size on the far side of the arena from the anchor:
    /// centred where the ray from the anchor through the arena's centre leaves the arena
    /// (towards the upper-right corner for an anchor at the centre), moved inside the arena.
    /// The paper's corner task and the scenarios of `scenarios/anchors/` are this rule's
    /// starts for their anchors.
    Behind,
}

/// The herding world and task: arena, agents, dynamics, reward and episode length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HerdingParams {
    /// Arena width W in metres (x runs over [0, W]).
    pub width: f64,
    /// Arena height H in metres (y runs over [0, H]).
    pub height: f64,
    /// The anchor point f* the followers are driven to (each episode's, when
    /// `anchor_region` is set: see [`HerdingParams::episode`]).
    pub anchor: [f64; 2],
    /// When set, every episode draws its own anchor uniformly in this rectangle, and the
    /// Q-networks are given the anchor as an input (a goal-conditioned Q).
    pub anchor_region: Option<Region>,
    /// Probability that each coordinate of a drawn anchor snaps to the nearer edge of
    /// `anchor_region` (its walls, for the whole arena): 0.5 puts a quarter of the episodes'
    /// anchors in a corner and half on a wall, which a uniform draw never does.
    pub anchor_edge_prob: f64,
    /// Length of one tick in seconds.
    pub dt: f64,
    /// Number of followers F.
    pub followers: usize,
    /// Number of leaders L.
    pub leaders: usize,
    /// Where followers start, uniformly.
    pub follower_start: Region,
    /// Where leaders start, uniformly.
    pub leader_start: Region,
    /// Where a leader starts relative to the anchor ([`LeaderStartRule`]).
    pub leader_start_rule: LeaderStartRule,
    /// Visibility radius delta of the delta-disk graph, metres.
    pub delta: f64,
    /// Leader speed u_l, m/s.
    pub leader_speed: f64,
    /// Follower speed cap as a fraction of u_l (0.5 in docs/model.md).
    pub follower_speed_factor: f64,
    /// Label horizon lambda, ticks.
    pub lambda: usize,
    /// Episode length T, ticks.
    pub horizon: usize,
    /// A follower within this distance of the anchor counts as herded (r), metres; with the
    /// `density` rule it is the radius for the paper's five followers.
    pub success_radius: f64,
    /// How the success radius grows with the number of followers ([`RadiusRule`]).
    pub success_radius_rule: RadiusRule,
    /// Disc radius of every robot in the physical world, metres.
    pub robot_radius: f64,
}

impl Default for HerdingParams {
    fn default() -> Self {
        Self {
            width: 3.0,
            height: 2.0,
            anchor: [0.0, 0.0],
            anchor_region: None,
            anchor_edge_prob: 0.0,
            dt: 1.0,
            followers: 5,
            leaders: 1,
            follower_start: Region { min: [1.0, 0.5], max: [2.0, 1.5] },
            leader_start: Region { min: [2.5, 1.5], max: [3.0, 2.0] },
            leader_start_rule: LeaderStartRule::Fixed,
            delta: 1.5,
            leader_speed: 0.1,
            follower_speed_factor: 0.5,
            lambda: 10,
            horizon: 100,
            success_radius: 0.5,
            success_radius_rule: RadiusRule::Fixed,
            robot_radius: 0.055,
        }
    }
}

/// A field of a parameter set with a value it may not take.
#[derive(Debug, Clone, PartialEq)]
pub struct InvalidParam {
    /// Dotted name of the field, as written in a scenario file.
    pub field: String,
    /// The offending value, printed.
    pub value: String,
    /// What the value must be instead.
    pub expected: &'static str,
}

impl fmt::Display for InvalidParam {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}` = {}: {}", self.field, self.value, self.expected)
    }
}

impl std::error::Error for InvalidParam {}

pub(crate) fn bad(field: &str, value: impl fmt::Debug, expected: &'static str) -> InvalidParam {
    InvalidParam { field: field.to_string(), value: format!("{value:?}"), expected }
}

pub(crate) fn positive(field: &str, v: f64) -> Result<(), InvalidParam> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, v, "must be a finite number > 0"))
    }
}

impl HerdingParams {
    /// The follower speed cap 0.5 * u_l, m/s.
    pub fn follower_speed_cap(&self) -> f64 {
        self.follower_speed_factor * self.leader_speed
    }

    /// The success radius r the followers must reach, metres: `success_radius` under the
    /// scenario's [`RadiusRule`].
    pub fn herd_radius(&self) -> f64 {
        match self.success_radius_rule {
            RadiusRule::Fixed => self.success_radius,
            RadiusRule::Density => self.success_radius * (self.followers as f64 / 5.0).sqrt(),
        }
    }

    /// Length of the Q-network input: 2F + 2L, and the anchor's two numbers when every
    /// episode draws its own ([`HerdingParams::goal_conditioned`]).
    pub fn input_len(&self) -> usize {
        2 * (self.followers + self.leaders) + if self.goal_conditioned() { 2 } else { 0 }
    }

    /// True when every episode draws its own anchor, which the Q input then carries.
    pub fn goal_conditioned(&self) -> bool {
        self.anchor_region.is_some()
    }

    /// The anchor of a Q input of this world ([`crate::model::ArenaState::write_q_input`], in f64
    /// or the replay's f32): its last two numbers when every episode draws its own, else `anchor`.
    pub fn input_anchor<T: Copy + Into<f64>>(&self, raw: &[T]) -> Vec2 {
        match raw {
            [.., x, y] if self.goal_conditioned() => [(*x).into(), (*y).into()],
            _ => self.anchor,
        }
    }

    /// The world of episode `episode` of the start stream `starts` under the run seed `seed`:
    /// its anchor drawn in `anchor_region` (when set; from a stream of its own, so that the
    /// starts of a fixed anchor are the paper's), and its leader start by
    /// `leader_start_rule`. Borrowed when neither changes anything.
    pub fn episode(&self, starts: Stream, seed: u64, episode: u64) -> Cow<'_, HerdingParams> {
        if self.anchor_region.is_none() && self.leader_start_rule == LeaderStartRule::Fixed {
            return Cow::Borrowed(self);
        }
        let mut p = self.clone();
        if let Some(r) = self.anchor_region {
            let mut rng = Rng::derive(Stream::Anchor, seed, episode, starts as u64);
            p.anchor = [rng.range(r.min[0], r.max[0]), rng.range(r.min[1], r.max[1])];
            if self.anchor_edge_prob > 0.0 {
                for k in 0..2 {
                    if rng.chance(self.anchor_edge_prob) {
                        let mid = 0.5 * (r.min[k] + r.max[k]);
                        p.anchor[k] = if p.anchor[k] < mid { r.min[k] } else { r.max[k] };
                    }
                }
            }
        }
        p.leader_start = p.leader_start_for(p.anchor);
        Cow::Owned(p)
    }

    /// Puts the anchor of every episode at `a` (a goal-conditioned world stays one, its region
    /// shrunk to the point, so that its networks still fit it).
    pub fn fix_anchor(&mut self, a: Vec2) {
        self.anchor = a;
        if self.anchor_region.is_some() {
            self.anchor_region = Some(Region { min: a, max: a });
        }
    }

    /// True when every episode's anchor is `anchor`.
    pub fn anchor_is_fixed(&self) -> bool {
        self.anchor_region.is_none_or(|r| r.min == self.anchor && r.max == self.anchor)
    }

    /// The same world with the anchor at `anchor` (and the leader start its rule gives).
    pub fn with_anchor(&self, anchor: Vec2) -> HerdingParams {
        let mut p = self.clone();
        p.anchor = anchor;
        p.leader_start = p.leader_start_for(anchor);
        p
    }

    /// The leader start region for an anchor at `a` under `leader_start_rule`.
    pub fn leader_start_for(&self, a: Vec2) -> Region {
        if self.leader_start_rule == LeaderStartRule::Fixed {
            return self.leader_start;
        }
        let (w, h) = (self.width, self.height);
        let c = [0.5 * w, 0.5 * h];
        let mut d = [c[0] - a[0], c[1] - a[1]];
        if d[0].abs() < 1e-9 && d[1].abs() < 1e-9 {
            d = [c[0], c[1]];
        }
        // the largest s with c + s d inside the arena
        let reach = |dk: f64, ck: f64, size: f64| {
            if dk > 0.0 {
                (size - ck) / dk
            } else if dk < 0.0 {
                -ck / dk
            } else {
                f64::INFINITY
            }
        };
        let s = reach(d[0], c[0], w).min(reach(d[1], c[1], h));
        let exit = [c[0] + s * d[0], c[1] + s * d[1]];
        let half =
            [0.5 * (self.leader_start.max[0] - self.leader_start.min[0]), 0.5 * (self.leader_start.max[1] - self.leader_start.min[1])];
        let centre = [exit[0].clamp(half[0], w - half[0]), exit[1].clamp(half[1], h - half[1])];
        Region { min: [centre[0] - half[0], centre[1] - half[1]], max: [centre[0] + half[0], centre[1] + half[1]] }
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        positive("width", self.width)?;
        positive("height", self.height)?;
        positive("dt", self.dt)?;
        positive("delta", self.delta)?;
        positive("leader_speed", self.leader_speed)?;
        positive("follower_speed_factor", self.follower_speed_factor)?;
        positive("success_radius", self.success_radius)?;
        if !(self.robot_radius.is_finite() && self.robot_radius >= 0.0) {
            return Err(bad("robot_radius", self.robot_radius, "must be a finite number >= 0"));
        }
        if self.followers == 0 {
            return Err(bad("followers", self.followers, "need at least one follower"));
        }
        if self.leaders == 0 {
            return Err(bad("leaders", self.leaders, "need at least one leader"));
        }
        if self.horizon == 0 {
            return Err(bad("horizon", self.horizon, "an episode needs at least one tick"));
        }
        if self.lambda == 0 {
            return Err(bad("lambda", self.lambda, "the label horizon needs at least one tick"));
        }
        let arena = Region { min: [0.0, 0.0], max: [self.width, self.height] };
        if !(self.anchor.iter().all(|v| v.is_finite()) && arena.contains(self.anchor)) {
            return Err(bad("anchor", self.anchor, "must lie inside the arena [0, width] x [0, height]"));
        }
        if let Some(r) = &self.anchor_region {
            let finite = r.min.iter().chain(r.max.iter()).all(|v| v.is_finite());
            if !finite || r.min[0] > r.max[0] || r.min[1] > r.max[1] || !(arena.contains(r.min) && arena.contains(r.max)) {
                return Err(bad("anchor_region", r, "min must be <= max, all finite, inside the arena [0, width] x [0, height]"));
            }
        }
        if !(0.0..=1.0).contains(&self.anchor_edge_prob) {
            return Err(bad("anchor_edge_prob", self.anchor_edge_prob, "a probability in [0, 1]"));
        }
        for (name, r) in [("follower_start", &self.follower_start), ("leader_start", &self.leader_start)] {
            let finite = r.min.iter().chain(r.max.iter()).all(|v| v.is_finite());
            if !finite || r.min[0] > r.max[0] || r.min[1] > r.max[1] {
                return Err(bad(name, r, "min must be <= max, all finite"));
            }
            if !(arena.contains(r.min) && arena.contains(r.max)) {
                return Err(bad(name, r, "start region must lie inside the arena [0, width] x [0, height]"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ArenaState;

    #[test]
    fn the_behind_rule_gives_the_starts_of_the_anchor_scenarios() {
        // scenarios/anchors/: each anchor with the leader start its file writes out
        let p = HerdingParams { leader_start_rule: LeaderStartRule::Behind, ..Default::default() };
        let cases = [
            ([0.0, 0.0], [2.5, 1.5], [3.0, 2.0]),
            ([3.0, 0.0], [0.0, 1.5], [0.5, 2.0]),
            ([0.0, 2.0], [2.5, 0.0], [3.0, 0.5]),
            ([3.0, 2.0], [0.0, 0.0], [0.5, 0.5]),
            ([1.5, 0.0], [1.25, 1.5], [1.75, 2.0]),
            ([1.5, 2.0], [1.25, 0.0], [1.75, 0.5]),
            ([0.0, 1.0], [2.5, 0.75], [3.0, 1.25]),
            ([3.0, 1.0], [0.0, 0.75], [0.5, 1.25]),
            ([1.5, 1.0], [2.5, 1.5], [3.0, 2.0]),
        ];
        for (a, min, max) in cases {
            let r = p.leader_start_for(a);
            for (got, want) in r.min.iter().chain(&r.max).zip(min.iter().chain(&max)) {
                assert!((got - want).abs() < 1e-12, "anchor {a:?}: {r:?}");
            }
        }
        // an anchor off the lines: the ray from (0.6, 1.2) through the centre leaves the arena
        // at (3, 2/3), the start is centred there
        let r = p.leader_start_for([0.6, 1.2]);
        assert!((r.max[0] - 3.0).abs() < 1e-12 && (r.min[1] + r.max[1] - 4.0 / 3.0).abs() < 1e-12, "{r:?}");
        // the fixed rule keeps the scenario's start
        assert_eq!(HerdingParams::default().leader_start_for([3.0, 2.0]), HerdingParams::default().leader_start);
    }

    #[test]
    fn an_edge_probability_puts_anchors_on_the_walls_and_in_the_corners() {
        let arena = Region { min: [0.0, 0.0], max: [3.0, 2.0] };
        let kinds = |q: f64| {
            let p = HerdingParams { anchor_region: Some(arena), anchor_edge_prob: q, ..Default::default() };
            let on = |v: f64, max: f64| v == 0.0 || v == max;
            let mut n = [0usize; 3]; // interior, wall, corner
            for e in 0..4000 {
                let a = p.episode(Stream::TrainInit, 3, e).anchor;
                assert!(arena.contains(a));
                n[on(a[0], 3.0) as usize + on(a[1], 2.0) as usize] += 1;
            }
            n
        };
        assert_eq!(kinds(0.0), [4000, 0, 0]);
        assert_eq!(kinds(1.0), [0, 0, 4000]);
        // 0.5: a quarter in a corner, half on a wall, a quarter inside
        let n = kinds(0.5);
        assert!((n[0] as i64 - 1000).abs() < 120 && (n[1] as i64 - 2000).abs() < 150 && (n[2] as i64 - 1000).abs() < 120, "{n:?}");
        let bad = HerdingParams { anchor_edge_prob: 1.5, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().field, "anchor_edge_prob");
    }

    #[test]
    fn episodes_draw_their_own_anchors_only_when_asked() {
        let fixed = HerdingParams::default();
        assert!(matches!(fixed.episode(Stream::EvalInit, 0, 3), Cow::Borrowed(_)));
        assert_eq!(fixed.input_len(), 12);
        let region = Region { min: [0.5, 0.25], max: [2.0, 1.75] };
        let p = HerdingParams { anchor_region: Some(region), leader_start_rule: LeaderStartRule::Behind, ..Default::default() };
        assert!(p.goal_conditioned() && !p.anchor_is_fixed());
        assert_eq!(p.input_len(), 14);
        let anchors: Vec<Vec2> = (0..200).map(|e| p.episode(Stream::EvalInit, 0, e).anchor).collect();
        assert!(anchors.iter().all(|&a| region.contains(a)));
        let spread =
            |k: usize| anchors.iter().map(|a| a[k]).fold(f64::MIN, f64::max) - anchors.iter().map(|a| a[k]).fold(f64::MAX, f64::min);
        assert!(spread(0) > 1.3 && spread(1) > 1.3, "{anchors:?}");
        // the same key the same anchor; another start stream or seed another one
        assert_eq!(p.episode(Stream::EvalInit, 0, 7).anchor, anchors[7]);
        assert_ne!(p.episode(Stream::TrainInit, 0, 7).anchor, anchors[7]);
        assert_ne!(p.episode(Stream::EvalInit, 1, 7).anchor, anchors[7]);
        // each episode's leader starts behind the flock from its anchor
        let e = p.episode(Stream::EvalInit, 0, 7);
        assert_eq!(e.leader_start, p.leader_start_for(anchors[7]));
        // the Q input ends with the episode's anchor
        let s = ArenaState::random(&e, &mut Rng::new(1));
        let mut v = vec![];
        s.write_q_input(&e, &mut v);
        assert_eq!(v.len(), 14);
        assert_eq!(v[12..], anchors[7]);
        // --anchor: every episode at the point, still goal-conditioned
        let mut q = p.clone();
        q.fix_anchor([2.5, 0.5]);
        assert!(q.anchor_is_fixed() && q.goal_conditioned());
        assert!((0..20).all(|e| q.episode(Stream::EvalInit, 0, e).anchor == [2.5, 0.5]));
        // a region outside the arena is refused by name
        let bad = HerdingParams { anchor_region: Some(Region { min: [0.0, 0.0], max: [3.5, 1.0] }), ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().field, "anchor_region");
    }
}
