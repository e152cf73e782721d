//! One arena's rapier2d world and its tick.

use crate::correction::{settle, Bounds};
use agents::model::{cap_speed, wall_rule, ArenaState, HerdingParams, Vec2, World, Worlds};
use rapier2d::dynamics::{CoefficientCombineRule, RigidBodyBuilder, RigidBodyHandle};
use rapier2d::geometry::ColliderBuilder;
use rapier2d::math::Vector;
use rapier2d::pipeline::PhysicsWorld;

/// Natural frequency of disc-disc contacts, Hz (disc-wall contacts get twice this, as in
/// rapier's defaults): stiffer than rapier's 30 Hz, it halves how deep driven discs sink into
/// each other at about the same cost per step.
const CONTACT_HZ: f32 = 120.0;

/// How the physical world is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PhysicsConfig {
    /// Robots are discs that collide with each other and the walls; off, they are points.
    pub collisions: bool,
    /// Rapier steps per tick (at least 1; 0 is taken as 1).
    pub substeps: u32,
    /// Rapier's solver iterations per step for discs (`num_solver_iterations`; 0: rapier's 4).
    /// Points always take 1: nothing touches them.
    pub solver_iterations: u32,
}

impl PhysicsConfig {
    /// Discs (`collisions` on) or points at `substeps` steps per tick, rapier's solver iterations.
    pub const fn new(collisions: bool, substeps: u32) -> Self {
        Self { collisions, substeps, solver_iterations: 0 }
    }
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self::new(true, 10)
    }
}

/// What happened during one tick besides the motion.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickReport {
    /// Commands with a NaN or infinite component, replaced by standing still.
    pub rejected: usize,
    /// The largest distance the correction pass moved a centre after rapier's substeps, metres:
    /// how far rapier's soft contacts (or f32 rounding) left a robot from the invariants.
    pub max_correction: f64,
}

/// One arena as a rapier2d world: four static walls and one dynamic body per robot.
///
/// The robots' centres are kept in f64 beside rapier's f32 bodies: each tick adds rapier's
/// displacement to them, so a robot that stands still keeps its position bit for bit. Rapier's
/// coordinates have their origin at the arena's centre, which halves the f32 rounding.
pub struct RapierArena {
    params: HerdingParams,
    cfg: PhysicsConfig,
    leaders: usize,
    world: PhysicsWorld,
    /// Leaders first, then followers: the order of [`ArenaState`].
    bodies: Vec<RigidBodyHandle>,
    /// Authoritative centres, same order as `bodies`.
    pos: Vec<Vec2>,
    /// This tick's velocities after cap and wall rule.
    vel: Vec<Vec2>,
    /// Where each body started this tick in rapier's f32.
    start: Vec<Vector>,
    /// Where rapier left each centre this tick, before the correction pass.
    integrated: Vec<Vec2>,
    /// The arena's centre: rapier's origin.
    origin: Vec2,
}

impl RapierArena {
    /// Builds the world for `leaders` leaders and `followers` followers of an arena of `p`.
    ///
    /// Until the first [`reset`](Self::reset) the robots stand on a grid spread over the arena.
    pub fn new(p: &HerdingParams, cfg: PhysicsConfig, leaders: usize, followers: usize) -> Self {
        let n = leaders + followers;
        let cols = ((n as f64 * p.width / p.height).sqrt().ceil() as usize).max(1);
        let rows = n.div_ceil(cols).max(1);
        let pos: Vec<Vec2> = (0..n)
            .map(|k| {
                let (c, r) = ((k % cols) as f64, (k / cols) as f64);
                [(c + 0.5) * p.width / cols as f64, (r + 0.5) * p.height / rows as f64]
            })
            .collect();
        let mut arena = Self {
            params: p.clone(),
            cfg,
            leaders,
            world: PhysicsWorld::new(),
            bodies: Vec::with_capacity(n),
            pos,
            vel: vec![[0.0, 0.0]; n],
            start: vec![Vector::ZERO; n],
            integrated: vec![[0.0, 0.0]; n],
            origin: [0.5 * p.width, 0.5 * p.height],
        };
        arena.settle_and_rebuild();
        arena
    }

    /// Number of leaders.
    pub fn leaders(&self) -> usize {
        self.leaders
    }

    /// Number of followers.
    pub fn followers(&self) -> usize {
        self.pos.len() - self.leaders
    }

    /// The configuration the world was built with.
    pub fn config(&self) -> PhysicsConfig {
        self.cfg
    }

    /// Teleports every robot to `s` at rest and forgets all contact history, so that an episode
    /// does not depend on the ones before it.
    ///
    /// With collisions on, the positions are first projected to a valid configuration: centres
    /// clamped into `[r, W-r] x [r, H-r]`, overlapping discs pushed apart deterministically. With
    /// collisions off they are clamped into `[0, W] x [0, H]`. A NaN coordinate goes to the lower
    /// bound, an infinite one to the nearer bound.
    ///
    /// # Panics
    /// When `s` has a different number of leaders or followers than the arena.
    pub fn reset(&mut self, s: &ArenaState) {
        assert_eq!(s.leaders.len(), self.leaders, "reset: leader count");
        assert_eq!(s.followers.len(), self.followers(), "reset: follower count");
        self.pos.clear();
        self.pos.extend(s.leaders.iter().chain(&s.followers));
        self.settle_and_rebuild();
    }

    /// One tick of `p.dt` seconds with these commanded velocities (m/s), one per leader and one
    /// per follower.
    ///
    /// Each command is checked (a NaN or infinite component makes it zero and is counted),
    /// capped (leaders at `p.leader_speed`, followers at `p.follower_speed_cap()`), passed through
    /// the wall rule at the robot's position at the start of the tick, and set as the body's
    /// velocity before every substep; contacts may deflect it within a substep.
    ///
    /// # Panics
    /// When a slice's length differs from the number of leaders or followers.
    pub fn step(&mut self, leader_v: &[Vec2], follower_v: &[Vec2]) -> TickReport {
        assert_eq!(leader_v.len(), self.leaders, "step: one velocity per leader");
        assert_eq!(follower_v.len(), self.followers(), "step: one velocity per follower");
        let p = &self.params;
        let mut report = TickReport::default();
        for (k, &v) in leader_v.iter().chain(follower_v).enumerate() {
            let cap = if k < self.leaders { p.leader_speed } else { p.follower_speed_cap() };
            // Checked before the cap: `cap_speed` turns an infinite component into NaN.
            let v = if v[0].is_finite() && v[1].is_finite() {
                cap_speed(v, cap)
            } else {
                report.rejected += 1;
                [0.0, 0.0]
            };
            self.vel[k] = wall_rule(self.pos[k], v, p);
        }

        // A body is borrowed mutably only when its value changes: `bodies[h]` as `&mut` marks
        // the body modified, and rapier then treats its island as changed (a full rebuild of its
        // solver contact graph) even when the setter found nothing to do.
        for (k, &h) in self.bodies.iter().enumerate() {
            self.start[k] = self.to_rapier(self.pos[k]);
            let body = &self.world.bodies[h];
            if body.translation() != self.start[k] || body.next_position().translation != self.start[k] {
                self.world.bodies[h].set_translation(self.start[k], true);
            }
        }
        for _ in 0..self.cfg.substeps.max(1) {
            for (k, &h) in self.bodies.iter().enumerate() {
                let v = f32s(self.vel[k]);
                if self.world.bodies[h].linvel() != v {
                    self.world.bodies[h].set_linvel(v, true);
                }
            }
            self.world.step();
        }

        for (k, &h) in self.bodies.iter().enumerate() {
            let (end, s, q) = (self.world.bodies[h].translation(), self.start[k], self.pos[k]);
            // The displacement is exact in f64; adding it to the f64 centre avoids re-rounding
            // positions that did not move.
            self.integrated[k] = [q[0] + (f64::from(end.x) - f64::from(s.x)), q[1] + (f64::from(end.y) - f64::from(s.y))];
        }
        self.pos.copy_from_slice(&self.integrated);
        self.correct();
        report.max_correction = self.integrated.iter().zip(&self.pos).map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1])).fold(0.0, f64::max);
        report
    }

    /// The robots' positions, metres.
    pub fn state(&self) -> ArenaState {
        let mut s = ArenaState { leaders: Vec::new(), followers: Vec::new() };
        self.write_state(&mut s);
        s
    }

    /// The robots' positions into `out`, reusing its buffers.
    pub fn write_state(&self, out: &mut ArenaState) {
        out.leaders.clear();
        out.leaders.extend_from_slice(&self.pos[..self.leaders]);
        out.followers.clear();
        out.followers.extend_from_slice(&self.pos[self.leaders..]);
    }

    /// A position in rapier's coordinates.
    fn to_rapier(&self, q: Vec2) -> Vector {
        f32s([q[0] - self.origin[0], q[1] - self.origin[1]])
    }

    /// The collision radius: zero when robots are points.
    fn disc_radius(&self) -> f64 {
        if self.cfg.collisions {
            self.params.robot_radius
        } else {
            0.0
        }
    }

    /// Enforces the invariants on `pos`: see [`settle`].
    fn correct(&mut self) {
        let r = self.disc_radius();
        settle(&mut self.pos, r, Bounds::for_discs(self.params.width, self.params.height, r));
    }

    /// Projects `pos` to a valid configuration and builds a fresh world with the robots at rest
    /// there. A fresh world (not teleports) so that no warm-start impulse of an earlier episode
    /// survives.
    fn settle_and_rebuild(&mut self) {
        self.correct();
        let p = &self.params;
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::ZERO;
        world.integration_parameters.dt = (p.dt / f64::from(self.cfg.substeps.max(1))) as f32;
        // Nothing reads rapier's statistics.
        world.physics_pipeline.counters.disable();
        if self.cfg.collisions {
            // Recycling keeps a pair's contact points while the pair moves less than 5 cm, about
            // a disc radius: discs sliding round each other then sank up to 6 mm into each other.
            world.integration_parameters.contact_recycling = false;
            world.integration_parameters.contact_softness.natural_frequency = CONTACT_HZ;
            world.integration_parameters.static_contact_softness.natural_frequency = 2.0 * CONTACT_HZ;
            if self.cfg.solver_iterations > 0 {
                world.integration_parameters.num_solver_iterations = self.cfg.solver_iterations as usize;
            }
        } else {
            // Nothing to solve between points: one solver pass per substep means one f32
            // position update per substep instead of four, so a quarter of the rounding.
            world.integration_parameters.num_solver_iterations = 1;
        }

        // Half extents of the arena around rapier's origin.
        let (hw, hh) = (0.5 * p.width as f32, 0.5 * p.height as f32);
        // Walls as thick as the arena is large, overlapping at the corners: nothing moving at
        // the capped speeds can cross one within a substep.
        let t = 2.0 * hw.max(hh);
        for (centre, half) in [
            ([-hw - 0.5 * t, 0.0], [0.5 * t, hh + t]),
            ([hw + 0.5 * t, 0.0], [0.5 * t, hh + t]),
            ([0.0, -hh - 0.5 * t], [hw + t, 0.5 * t]),
            ([0.0, hh + 0.5 * t], [hw + t, 0.5 * t]),
        ] {
            let wall = ColliderBuilder::cuboid(half[0], half[1]).translation(Vector::new(centre[0], centre[1]));
            world.insert_collider(frictionless(wall), None);
        }

        self.bodies.clear();
        let r = self.disc_radius() as f32;
        for q in &self.pos {
            let body = RigidBodyBuilder::dynamic()
                .translation(self.to_rapier(*q))
                .lock_rotations()
                .gravity_scale(0.0)
                .linear_damping(0.0)
                .angular_damping(0.0)
                .can_sleep(false);
            let handle = if r > 0.0 {
                world.insert(body, frictionless(ColliderBuilder::ball(r))).0
            } else {
                // Points: no collider, so nothing can touch them; the wall rule keeps them in.
                world.insert_body(body.additional_mass(1.0))
            };
            self.bodies.push(handle);
        }
        self.world = world;
    }
}

impl World for RapierArena {
    fn reset(&mut self, s: &ArenaState) {
        RapierArena::reset(self, s);
    }

    fn step(&mut self, leader_v: &[Vec2], follower_v: &[Vec2]) -> usize {
        RapierArena::step(self, leader_v, follower_v).rejected
    }

    fn write_state(&self, out: &mut ArenaState) {
        RapierArena::write_state(self, out);
    }
}

/// The builder of rapier worlds of `cfg` for evaluation, validation and in-process training:
/// the arena the world process steps.
pub fn rapier_worlds(cfg: PhysicsConfig) -> Worlds {
    let mut name = format!("rapier, collisions {}, {} substeps", if cfg.collisions { "on" } else { "off" }, cfg.substeps.max(1));
    if cfg.solver_iterations > 0 {
        name += &format!(", {} solver iterations", cfg.solver_iterations);
    }
    Worlds::new(name, move |p: &HerdingParams| Box::new(RapierArena::new(p, cfg, p.leaders, p.followers)) as Box<dyn World>)
}

/// No friction and no bounce, whatever the other collider says.
fn frictionless(c: ColliderBuilder) -> ColliderBuilder {
    c.friction(0.0)
        .friction_combine_rule(CoefficientCombineRule::Min)
        .restitution(0.0)
        .restitution_combine_rule(CoefficientCombineRule::Min)
}

/// A velocity (or any vector) in rapier's f32.
fn f32s(v: Vec2) -> Vector {
    Vector::new(v[0] as f32, v[1] as f32)
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_arena_can_move_to_another_thread() {
        fn send<T: Send>() {}
        send::<super::RapierArena>();
    }
}
