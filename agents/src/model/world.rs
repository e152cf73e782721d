//! The world an episode is played in: where the robots are and how one tick of commanded
//! velocities moves them. [`PointWorld`] is the herding model's own integration (robots are
//! points, walls stop what would cross them); the rapier world of discs (the `physics` crate)
//! is the other. Evaluation, validation and in-process training step a [`World`] the same way
//! the world process steps its arenas, so an in-process figure is the figure of the world it
//! names.
//!
//! ```
//! use agents::model::{step, ArenaState, HerdingParams, PointWorld, World, Worlds};
//! let p = HerdingParams::default();
//! let s = ArenaState { leaders: vec![[2.0, 1.0]], followers: vec![[1.5, 1.0]] };
//! let mut w = Worlds::points().make(&p);
//! w.reset(&s);
//! w.step_headings(&[4], &p);
//! assert_eq!(w.state(), step(&s, &[4], &p)); // the point world is the model, bit for bit
//! # let _ = PointWorld::new(&p);
//! ```

use super::herding::{advance, candidate, cap_speed, follower_velocity, velocities, ArenaState, Vec2};
use super::params::HerdingParams;
use std::fmt;
use std::sync::Arc;

/// One arena's world: the robots' positions and their tick.
pub trait World: Send {
    /// Places every robot at rest at `s` (a world of discs first separates overlapping ones
    /// and keeps them inside the walls: read [`World::state`] for where they are).
    fn reset(&mut self, s: &ArenaState);

    /// One tick of commanded velocities (m/s), one per leader and one per follower; returns
    /// how many were refused as non-finite (those robots hold still).
    fn step(&mut self, leader_v: &[Vec2], follower_v: &[Vec2]) -> usize;

    /// Where every robot is, into `out` (its buffers reused).
    fn write_state(&self, out: &mut ArenaState);

    /// Every robot's heading (rad; leaders, then followers) where its robots have one (a
    /// unicycle's); `None` for points and discs.
    fn headings(&self) -> Option<Vec<f64>> {
        None
    }

    /// Where every robot is.
    fn state(&self) -> ArenaState {
        let mut s = ArenaState { leaders: vec![], followers: vec![] };
        self.write_state(&mut s);
        s
    }

    /// One tick in which every leader takes its heading and every follower its eq. 7
    /// velocity from where the leaders are now: what the robot processes command.
    fn step_headings(&mut self, headings: &[usize], p: &HerdingParams) {
        let s = self.state();
        let (mut lv, mut fv) = (vec![], vec![]);
        velocities(&s, headings, p, &mut lv, &mut fv);
        self.step(&lv, &fv);
    }
}

/// The herding model's point masses with the world's checks: a non-finite command is refused,
/// a command is capped at its robot's speed limit, the wall rule stops what would cross a wall.
/// With the model's own commands it is [`super::step`] bit for bit.
#[derive(Debug, Clone)]
pub struct PointWorld {
    p: HerdingParams,
    state: ArenaState,
}

impl PointWorld {
    /// A point world of `p`'s robot counts, every robot at the origin until the first reset.
    pub fn new(p: &HerdingParams) -> Self {
        Self { p: p.clone(), state: ArenaState { leaders: vec![[0.0; 2]; p.leaders], followers: vec![[0.0; 2]; p.followers] } }
    }

    /// Caps `v` at `cap` unless it is within rounding of it (a heading of exactly u_l must stay
    /// bit for bit what the model computes).
    fn cap(v: Vec2, cap: f64) -> Vec2 {
        if v[0] * v[0] + v[1] * v[1] > cap * cap * (1.0 + 1e-9) {
            cap_speed(v, cap)
        } else {
            v
        }
    }
}

impl World for PointWorld {
    fn reset(&mut self, s: &ArenaState) {
        self.state.clone_from(s);
    }

    fn step(&mut self, leader_v: &[Vec2], follower_v: &[Vec2]) -> usize {
        let p = &self.p;
        let mut rejected = 0;
        let mut go = |pos: &mut Vec2, v: Vec2, cap: f64| {
            if v[0].is_finite() && v[1].is_finite() {
                *pos = advance(*pos, Self::cap(v, cap), p);
            } else {
                rejected += 1;
            }
        };
        for (pos, &v) in self.state.leaders.iter_mut().zip(leader_v) {
            go(pos, v, p.leader_speed);
        }
        for (pos, &v) in self.state.followers.iter_mut().zip(follower_v) {
            go(pos, v, p.follower_speed_cap());
        }
        rejected
    }

    fn write_state(&self, out: &mut ArenaState) {
        out.clone_from(&self.state);
    }

    /// [`super::step`] in place: the followers flee the leaders where they start the tick.
    fn step_headings(&mut self, headings: &[usize], p: &HerdingParams) {
        assert_eq!(headings.len(), self.state.leaders.len(), "one heading per leader");
        for f in &mut self.state.followers {
            *f = advance(*f, follower_velocity(*f, &self.state.leaders, p), p);
        }
        for (l, &k) in self.state.leaders.iter_mut().zip(headings) {
            *l = candidate(*l, k, p);
        }
    }
}

/// A function that builds a fresh world for a parameter set.
type MakeWorld = dyn Fn(&HerdingParams) -> Box<dyn World> + Send + Sync;

/// How to build the worlds of a run: one per arena, episode or validation start. Cheap to
/// clone; its name says which world it builds (`points`, `rapier discs`, ...).
#[derive(Clone)]
pub struct Worlds {
    name: String,
    make: Arc<MakeWorld>,
}

impl Worlds {
    /// Worlds built by `make`, called `name`.
    pub fn new(name: impl Into<String>, make: impl Fn(&HerdingParams) -> Box<dyn World> + Send + Sync + 'static) -> Self {
        Self { name: name.into(), make: Arc::new(make) }
    }

    /// The herding model's point masses ([`PointWorld`]).
    pub fn points() -> Self {
        Self::new("points", |p| Box::new(PointWorld::new(p)))
    }

    /// A fresh world for `p`.
    pub fn make(&self, p: &HerdingParams) -> Box<dyn World> {
        (self.make)(p)
    }

    /// Which world this builds.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Default for Worlds {
    fn default() -> Self {
        Self::points()
    }
}

impl fmt::Debug for Worlds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Worlds({})", self.name)
    }
}

impl PartialEq for Worlds {
    /// Two builders of the same name build the same world.
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{step, Rng};

    #[test]
    fn the_point_world_is_the_model_bit_for_bit_and_refuses_what_is_not_finite() {
        let p = HerdingParams { leaders: 2, followers: 6, ..Default::default() };
        let mut rng = Rng::new(3);
        let mut w = PointWorld::new(&p);
        let mut s = ArenaState::random(&p, &mut rng);
        w.reset(&s);
        for t in 0..300 {
            let headings = [rng.below(8), (t * 3) % 8];
            w.step_headings(&headings, &p);
            s = step(&s, &headings, &p);
            assert_eq!(w.state(), s, "tick {t}");
        }
        let before = w.state();
        assert_eq!(w.step(&[[f64::NAN, 0.0], [0.0, f64::INFINITY]], &[[0.0; 2]; 6]), 2);
        assert_eq!(w.state(), before);
        // a command above the cap is capped: a leader moves at most u_l per tick
        w.reset(&ArenaState { leaders: vec![[1.5, 1.0], [1.0, 1.0]], followers: before.followers.clone() });
        w.step(&[[5.0, 0.0], [0.0, 0.0]], &[[0.0; 2]; 6]);
        assert!((w.state().leaders[0][0] - 1.6).abs() < 1e-12);
    }
}
