//! The world of GRITSbots: every robot a unicycle stepped as the Robotarium steps it, kept
//! apart and inside the arena by barrier certificates, driven through the near-identity map.
//!
//! One tick of the herding model (a leader's step of u_l dt = 0.1 m) is
//! [`UnicycleConfig::iterations_per_step`] Robotarium iterations (30: 0.99 s of robot time):
//! the single-integrator velocity each robot wants for the tick (the leader's heading, a
//! follower's eq. 7 velocity, capped as in the model) is spread over them, and every iteration
//! passes it through the barrier certificate, the map to (v, omega), the wheel limit and the
//! unicycle step. A robot's position in the herding state is its controlled point, 5 cm ahead
//! of its centre. An episode starts with the waypoint phase: the robots stand at their
//! staging poses ([`staging`]) and drive to the episode's start through the same certificate;
//! the episode begins when every one is within [`UnicycleConfig::arrival_error`] of its start,
//! when none moves any more, or after [`UnicycleConfig::waypoint_iterations`].
//!
//! ```
//! use agents::model::{ArenaState, HerdingParams, World};
//! use robotarium::{UnicycleConfig, UnicycleWorld};
//! let p = HerdingParams::default();
//! let mut w = UnicycleWorld::new(&p, UnicycleConfig::default());
//! w.reset(&ArenaState { leaders: vec![[2.5, 1.5]], followers: vec![[1.5, 1.0]; 5].iter().enumerate().map(|(i, f)| [f[0] + 0.2 * i as f64, f[1]]).collect() });
//! let s = w.state();
//! assert!((s.leaders[0][0] - 2.5).abs() < 0.02 && (s.leaders[0][1] - 1.5).abs() < 0.02);
//! w.step_headings(&[4], &p); // heading 4: -x
//! assert!((w.state().leaders[0][0] - (s.leaders[0][0] - 0.1)).abs() < 0.01);
//! ```

use crate::barrier::{Barrier, Boundary, Precision};
use crate::gritsbot::{clip_velocities, si_point, si_to_uni, unicycle_step, wheel_limit, Pose, DT, PROJECTION_DISTANCE};
use agents::model::{ArenaState, HerdingParams, Vec2, World, Worlds};

/// The world's constants: the Robotarium's, and the waypoint phase's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UnicycleConfig {
    /// Robotarium iterations per tick of the model.
    pub iterations_per_step: usize,
    /// The barrier certificate's gain.
    pub barrier_gain: f64,
    /// How far apart the controlled points stay (m).
    pub safety_radius: f64,
    /// The certificate's magnitude limit (m/s).
    pub magnitude_limit: f64,
    /// The waypoint controller's gain (1/s).
    pub waypoint_gain: f64,
    /// The waypoint controller's speed limit (m/s).
    pub waypoint_speed: f64,
    /// A robot within this of its start has arrived (m).
    pub arrival_error: f64,
    /// The waypoint phase's longest duration (iterations).
    pub waypoint_iterations: usize,
    /// How the certificate's QP is solved: as `rps` solves it, or exactly.
    pub precision: Precision,
}

impl Default for UnicycleConfig {
    /// The Robotarium's constants: 30 iterations per tick, the certificate's defaults (gain
    /// 100, 0.17 m, 0.2 m/s), `create_si_position_controller`'s gain and 0.15 m/s, arrival
    /// within 2 cm, at most 1500 iterations (49.5 s) of waypoint driving, the certificate solved
    /// as `rps` solves it.
    fn default() -> Self {
        Self {
            iterations_per_step: 30,
            barrier_gain: 100.0,
            safety_radius: 0.17,
            magnitude_limit: 0.2,
            waypoint_gain: 1.0,
            waypoint_speed: 0.15,
            arrival_error: 0.02,
            waypoint_iterations: 1500,
            precision: Precision::Rps,
        }
    }
}

/// A controlled point moving less than this in an iteration is standing still (m): at the
/// waypoint controller's gain a robot 2 cm from its start still moves 0.66 mm.
const STILL: f64 = 1e-4;

/// What the world did, summed since it was built.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UnicycleStats {
    /// Robotarium iterations stepped.
    pub iterations: u64,
    /// Iterations whose certificate had to solve its QP.
    pub qp_solves: u64,
    /// Iterations whose QP gave no answer: every robot held still.
    pub qp_failures: u64,
    /// Iterations of the last waypoint phase.
    pub last_waypoint_iterations: usize,
    /// Whether every robot reached its start in the last waypoint phase.
    pub last_arrived: bool,
}

/// The staging poses of `n` robots in the arena of `p` (paper frame): rows of eight across the
/// middle, 0.35 m apart in y, facing +x. Every episode's waypoint phase starts here, as an
/// experiment on the testbed starts from where the robots were placed.
pub fn staging(n: usize, p: &HerdingParams) -> Vec<Pose> {
    let cols = n.clamp(1, 8);
    let rows = n.div_ceil(cols);
    (0..n)
        .map(|i| {
            let (c, r) = ((i % cols) as f64, (i / cols) as f64);
            let x = if cols == 1 { 0.5 * p.width } else { 0.3 + c * (p.width - 0.6) / (cols - 1) as f64 };
            let y = 0.5 * p.height + 0.35 * (r - 0.5 * (rows - 1) as f64);
            [x, y, 0.0]
        })
        .collect()
}

/// One arena of GRITSbots (leaders first, then followers).
#[derive(Debug, Clone)]
pub struct UnicycleWorld {
    p: HerdingParams,
    cfg: UnicycleConfig,
    barrier: Barrier,
    poses: Vec<Pose>,
    stats: UnicycleStats,
}

impl UnicycleWorld {
    /// A world of `p`'s robots at their staging poses.
    pub fn new(p: &HerdingParams, cfg: UnicycleConfig) -> Self {
        let boundary = Boundary { x_min: 0.0, x_max: p.width, y_min: 0.0, y_max: p.height };
        let barrier = Barrier {
            gain: cfg.barrier_gain,
            safety_radius: cfg.safety_radius,
            magnitude_limit: cfg.magnitude_limit,
            boundary,
            precision: cfg.precision,
        };
        Self { p: p.clone(), cfg, barrier, poses: staging(p.leaders + p.followers, p), stats: UnicycleStats::default() }
    }

    /// Every robot's pose (centre and heading; leaders first), paper frame.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// What the world did since it was built.
    pub fn stats(&self) -> UnicycleStats {
        self.stats
    }

    /// The controlled points.
    fn points(&self) -> Vec<[f64; 2]> {
        self.poses.iter().map(|&q| si_point(q, PROJECTION_DISTANCE)).collect()
    }

    /// One Robotarium iteration with these wanted single-integrator velocities, the robots'
    /// controlled points being `x` ([`Self::points`]).
    fn iterate(&mut self, wanted: &[[f64; 2]], x: &[[f64; 2]]) {
        let dxi = match self.barrier.filter(wanted, x) {
            Ok(f) => {
                self.stats.qp_solves += f.solved as u64;
                f.velocities
            }
            // no certified velocities: every robot holds still this iteration
            Err(_) => {
                self.stats.qp_failures += 1;
                vec![[0.0; 2]; wanted.len()]
            }
        };
        for (pose, v) in self.poses.iter_mut().zip(&dxi) {
            let (v, w) = si_to_uni(*v, *pose, PROJECTION_DISTANCE);
            let (v, w) = wheel_limit(v, w);
            let (v, w) = clip_velocities(v, w);
            *pose = unicycle_step(*pose, v, w);
        }
        self.stats.iterations += 1;
    }

    /// The waypoint phase: from the staging poses to `targets`.
    fn drive_to(&mut self, targets: &[[f64; 2]]) {
        self.poses = staging(targets.len(), &self.p);
        let (k, vmax, err) = (self.cfg.waypoint_gain, self.cfg.waypoint_speed, self.cfg.arrival_error);
        let mut n = 0;
        let mut x = self.points();
        let arrived = loop {
            let there: Vec<bool> = x.iter().zip(targets).map(|(a, b)| (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) <= err * err).collect();
            if there.iter().all(|&t| t) {
                break true;
            }
            if n >= self.cfg.waypoint_iterations {
                break false;
            }
            // create_si_position_controller: proportional, capped in magnitude
            let wanted: Vec<[f64; 2]> = x
                .iter()
                .zip(targets)
                .map(|(a, b)| {
                    let v = [k * (b[0] - a[0]), k * (b[1] - a[1])];
                    let m = (v[0] * v[0] + v[1] * v[1]).sqrt();
                    if m > vmax {
                        [v[0] * vmax / m, v[1] * vmax / m]
                    } else {
                        v
                    }
                })
                .collect();
            n += 1;
            self.iterate(&wanted, &x);
            let before = std::mem::replace(&mut x, self.points());
            // the ones not there are held by the certificate: the phase is over
            let moved = |(a, b): (&[f64; 2], &[f64; 2])| (a[0] - b[0]).hypot(a[1] - b[1]);
            if before.iter().zip(&x).map(moved).zip(&there).all(|(d, &t)| t || d < STILL) {
                break false;
            }
        };
        self.stats.last_waypoint_iterations = n;
        self.stats.last_arrived = arrived;
    }
}

impl World for UnicycleWorld {
    fn reset(&mut self, s: &ArenaState) {
        let targets: Vec<[f64; 2]> = s.leaders.iter().chain(&s.followers).copied().collect();
        self.drive_to(&targets);
    }

    fn step(&mut self, leader_v: &[Vec2], follower_v: &[Vec2]) -> usize {
        let p = &self.p;
        // a tick's displacement spread over its iterations
        let per = p.dt / (self.cfg.iterations_per_step as f64 * DT);
        let mut rejected = 0;
        let mut want = |v: Vec2, cap: f64| {
            if !(v[0].is_finite() && v[1].is_finite()) {
                rejected += 1;
                return [0.0; 2];
            }
            let v = if v[0] * v[0] + v[1] * v[1] > cap * cap * (1.0 + 1e-9) { agents::model::cap_speed(v, cap) } else { v };
            [v[0] * per, v[1] * per]
        };
        let mut wanted: Vec<[f64; 2]> = Vec::with_capacity(leader_v.len() + follower_v.len());
        for &v in leader_v {
            wanted.push(want(v, p.leader_speed));
        }
        for &v in follower_v {
            wanted.push(want(v, p.follower_speed_cap()));
        }
        for _ in 0..self.cfg.iterations_per_step {
            let x = self.points();
            self.iterate(&wanted, &x);
        }
        rejected
    }

    fn headings(&self) -> Option<Vec<f64>> {
        Some(self.poses.iter().map(|q| q[2]).collect())
    }

    fn write_state(&self, out: &mut ArenaState) {
        let x = self.points();
        let l = self.p.leaders;
        out.leaders.clear();
        out.leaders.extend_from_slice(&x[..l]);
        out.followers.clear();
        out.followers.extend_from_slice(&x[l..]);
    }
}

/// The builder of unicycle worlds of `cfg` for every command that plays episodes.
pub fn unicycle_worlds(cfg: UnicycleConfig) -> Worlds {
    Worlds::new("unicycles (GRITSbots, barrier certificates)", move |p: &HerdingParams| {
        Box::new(UnicycleWorld::new(p, cfg)) as Box<dyn World>
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use agents::model::Rng;

    /// A crowded run of `cfg`: 12 robots driving at each other and the walls for 2000
    /// iterations; the closest two controlled points came, the closest two centres, the smallest
    /// margin of a point to a wall, and the world's statistics.
    fn crowded_run(cfg: UnicycleConfig) -> (f64, f64, f64, UnicycleStats) {
        let p = HerdingParams { leaders: 2, followers: 10, ..Default::default() };
        let mut w = UnicycleWorld::new(&p, cfg);
        let mut rng = Rng::new(7);
        let (mut min_pair, mut min_centres, mut min_wall) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for it in 0..2000 {
            // every 100 iterations each robot picks a random point to rush to at full speed
            let x = w.points();
            let wanted: Vec<[f64; 2]> = if it % 100 == 0 {
                let targets: Vec<[f64; 2]> = (0..12).map(|_| [rng.range(0.0, 3.0), rng.range(0.0, 2.0)]).collect();
                targets.iter().zip(&x).map(|(t, a)| agents::model::cap_speed([(t[0] - a[0]) * 10.0, (t[1] - a[1]) * 10.0], 0.2)).collect()
            } else {
                // keep rushing into the middle
                x.iter().map(|a| agents::model::cap_speed([(1.5 - a[0]) * 10.0, (1.0 - a[1]) * 10.0], 0.2)).collect()
            };
            w.iterate(&wanted, &x);
            let x = w.points();
            let theta = w.headings().unwrap_or_default();
            let c: Vec<[f64; 2]> =
                x.iter().zip(&theta).map(|(q, t)| [q[0] - PROJECTION_DISTANCE * t.cos(), q[1] - PROJECTION_DISTANCE * t.sin()]).collect();
            for i in 0..x.len() {
                min_wall = min_wall.min(x[i][0]).min(x[i][1]).min(3.0 - x[i][0]).min(2.0 - x[i][1]);
                for j in i + 1..x.len() {
                    min_pair = min_pair.min((x[i][0] - x[j][0]).hypot(x[i][1] - x[j][1]));
                    min_centres = min_centres.min((c[i][0] - c[j][0]).hypot(c[i][1] - c[j][1]));
                }
            }
        }
        (min_pair, min_centres, min_wall, w.stats())
    }

    /// No pair of controlled points comes closer than the safety radius (less the solver's
    /// tolerance) and no point leaves the arena, with the certificate solved either way.
    #[test]
    fn a_crowded_run_keeps_everyone_apart_and_inside() {
        for precision in [Precision::Rps, Precision::Exact] {
            let (min_pair, _, min_wall, s) = crowded_run(UnicycleConfig { precision, ..Default::default() });
            assert!(s.qp_solves > 500 && s.qp_failures == 0, "{precision:?}: {s:?}");
            assert!(min_pair >= 0.17 - 2e-3, "{precision:?}: closest pair {min_pair}");
            assert!(min_wall > 0.0, "{precision:?}: a point left the arena: {min_wall}");
        }
    }

    /// At a safety radius of 0.21 m the centres stay 0.11 m apart (the Robotarium's collision
    /// check) however the robots face.
    #[test]
    fn a_safety_radius_of_0_21_m_keeps_the_centres_a_robot_apart() {
        let (min_pair, min_centres, _, s) = crowded_run(UnicycleConfig { safety_radius: 0.21, ..Default::default() });
        assert!(s.qp_failures == 0, "{s:?}");
        assert!(min_pair >= 0.21 - 2e-3, "closest points {min_pair}");
        assert!(min_centres >= 0.11 - 2e-3, "closest centres {min_centres}");
    }

    /// A start of the default world whose robots are farther apart than the safety radius.
    fn separated_start() -> ArenaState {
        ArenaState { leaders: vec![[2.6, 1.6]], followers: (0..5).map(|i| [1.0 + 0.25 * i as f64, 0.8]).collect() }
    }

    #[test]
    fn the_waypoint_phase_reaches_separated_starts() {
        let p = HerdingParams::default();
        let mut w = UnicycleWorld::new(&p, UnicycleConfig::default());
        let s = separated_start();
        w.reset(&s);
        let st = w.stats();
        assert!(st.last_arrived && st.last_waypoint_iterations > 50, "{st:?}");
        let got = w.state();
        for (a, b) in got.leaders.iter().chain(&got.followers).zip(s.leaders.iter().chain(&s.followers)) {
            assert!((a[0] - b[0]).hypot(a[1] - b[1]) <= 0.02, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn a_non_finite_command_is_refused_and_the_robot_holds() {
        let p = HerdingParams::default();
        let mut w = UnicycleWorld::new(&p, UnicycleConfig::default());
        w.reset(&separated_start());
        let before = w.state();
        assert_eq!(w.step(&[[f64::NAN, 0.0]], &[[0.0; 2]; 5]), 1);
        let after = w.state();
        assert!((before.leaders[0][0] - after.leaders[0][0]).abs() < 1e-9);
    }
}
