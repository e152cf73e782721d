//! The arenas the world steps: rapier2d discs and walls, or the paper's point masses.

use crate::msg::Pose;
use crate::scenario::{Engine, Scenario};
use agents::model::{self, ArenaState};
use physics::{PhysicsConfig, RapierArena};

/// The paper's point masses: the herding model's own integration, with the world's checks.
#[derive(Debug, Clone)]
pub struct IdealArena {
    p: agents::model::HerdingParams,
    state: ArenaState,
}

impl IdealArena {
    /// Caps `v` at `cap` unless it is within rounding of it (a heading of exactly u_l must stay
    /// bit for bit what the model computes).
    fn cap(v: [f64; 2], cap: f64) -> [f64; 2] {
        if v[0] * v[0] + v[1] * v[1] > cap * cap * (1.0 + 1e-9) {
            model::cap_speed(v, cap)
        } else {
            v
        }
    }

    fn step(&mut self, lv: &[[f64; 2]], fv: &[[f64; 2]]) -> usize {
        let mut rejected = 0;
        let p = &self.p;
        let mut go = |pos: &mut [f64; 2], v: [f64; 2], cap: f64| {
            if !(v[0].is_finite() && v[1].is_finite()) {
                rejected += 1;
                return;
            }
            *pos = model::advance(*pos, Self::cap(v, cap), p);
        };
        for (pos, &v) in self.state.leaders.iter_mut().zip(lv) {
            go(pos, v, p.leader_speed);
        }
        for (pos, &v) in self.state.followers.iter_mut().zip(fv) {
            go(pos, v, p.follower_speed_cap());
        }
        rejected
    }
}

/// One arena of the world, in either engine.
pub enum Arena {
    /// rapier2d.
    Rapier(Box<RapierArena>),
    /// The herding model's point masses.
    Ideal(Box<IdealArena>),
}

impl Arena {
    /// An arena of `scenario`'s engine.
    pub fn new(scenario: &Scenario) -> Self {
        let p = &scenario.herding;
        match scenario.run.engine {
            Engine::Rapier => {
                let cfg = PhysicsConfig { collisions: scenario.run.collisions, substeps: scenario.run.substeps };
                Self::Rapier(Box::new(RapierArena::new(p, cfg, p.leaders, p.followers)))
            }
            Engine::Ideal => Self::Ideal(Box::new(IdealArena {
                p: p.clone(),
                state: ArenaState { leaders: vec![[0.0; 2]; p.leaders], followers: vec![[0.0; 2]; p.followers] },
            })),
        }
    }

    /// Places every robot (the rapier arena first separates overlapping discs).
    pub fn reset(&mut self, s: &ArenaState) {
        match self {
            Self::Rapier(w) => w.reset(s),
            Self::Ideal(w) => w.state = s.clone(),
        }
    }

    /// One tick of the commanded velocities; returns the commands refused as non-finite.
    pub fn step(&mut self, lv: &[[f64; 2]], fv: &[[f64; 2]]) -> usize {
        match self {
            Self::Rapier(w) => w.step(lv, fv).rejected,
            Self::Ideal(w) => w.step(lv, fv),
        }
    }

    /// Where every robot is.
    pub fn state(&self) -> ArenaState {
        match self {
            Self::Rapier(w) => w.state(),
            Self::Ideal(w) => w.state.clone(),
        }
    }
}

/// The poses of a state, leaders first.
pub(super) fn poses_of(s: &ArenaState) -> impl Iterator<Item = Pose> + '_ {
    s.leaders.iter().chain(s.followers.iter()).map(|p| Pose { x: p[0], y: p[1] })
}
