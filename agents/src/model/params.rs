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

use serde::{Deserialize, Serialize};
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

/// The herding world and task: arena, agents, dynamics, reward and episode length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HerdingParams {
    /// Arena width W in metres (x runs over [0, W]).
    pub width: f64,
    /// Arena height H in metres (y runs over [0, H]).
    pub height: f64,
    /// The anchor point f* the followers are driven to.
    pub anchor: [f64; 2],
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
            dt: 1.0,
            followers: 5,
            leaders: 1,
            follower_start: Region { min: [1.0, 0.5], max: [2.0, 1.5] },
            leader_start: Region { min: [2.5, 1.5], max: [3.0, 2.0] },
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

    /// Length of the Q-network input: 2F + 2L.
    pub fn input_len(&self) -> usize {
        2 * (self.followers + self.leaders)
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
