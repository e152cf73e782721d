//! A disc driven straight at a wall stops at the wall: rapier's wall collider stops it, it does
//! not tunnel, and the correction pass has next to nothing to do.

mod common;

use agents::model::{ArenaState, HerdingParams, Vec2};
use physics::{PhysicsConfig, RapierArena};

/// Drives one leader from `from` along `dir` (far above the cap) for `ticks` ticks; returns its
/// final position and the largest correction the pass made.
fn drive(p: &HerdingParams, cfg: PhysicsConfig, from: Vec2, dir: Vec2, ticks: usize) -> (Vec2, f64) {
    let mut arena = RapierArena::new(p, cfg, 1, 1);
    // The follower waits in a far corner, out of the way.
    let far = [if from[0] < 0.5 * p.width { p.width } else { 0.0 }, if from[1] < 0.5 * p.height { p.height } else { 0.0 }];
    arena.reset(&ArenaState { leaders: vec![from], followers: vec![far] });
    let mut worst = 0.0f64;
    for _ in 0..ticks {
        let report = arena.step(&[[10.0 * dir[0], 10.0 * dir[1]]], &[[0.0, 0.0]]);
        worst = worst.max(report.max_correction);
    }
    (arena.state().leaders[0], worst)
}

/// Straight at each wall from `gap` before it; the wall rule lets the last tick's move end with
/// the centre between the wall's face and `r` inside it, so only the wall collider can stop it.
/// `max_sink` is how deep rapier may let the disc into the wall before the correction pass.
fn check_every_wall(p: &HerdingParams, cfg: PhysicsConfig, gap: f64, max_sink: f64, ticks: usize) {
    let r = p.robot_radius;
    let (w, h) = (p.width, p.height);
    let cases: [(Vec2, Vec2, usize, f64); 4] = [
        ([gap, 1.0], [-1.0, 0.0], 0, r),
        ([w - gap, 1.0], [1.0, 0.0], 0, w - r),
        ([1.5, gap], [0.0, -1.0], 1, r),
        ([1.5, h - gap], [0.0, 1.0], 1, h - r),
    ];
    for (from, dir, axis, stop) in cases {
        let (end, worst) = drive(p, cfg, from, dir, ticks);
        assert!((end[axis] - stop).abs() < 1e-3, "{cfg:?} from {from:?} along {dir:?}: stopped at {end:?}, the wall is at {stop}");
        assert!((end[1 - axis] - from[1 - axis]).abs() < 1e-6, "{cfg:?}: slid sideways to {end:?}");
        assert!(worst < max_sink, "{cfg:?} from {from:?}: rapier let the disc {worst} m into the wall");
    }
}

#[test]
fn a_disc_at_leader_speed_stops_at_every_wall() {
    // 0.45, 0.35, 0.25, 0.15, then 0.05 would put the centre inside the disc's radius.
    check_every_wall(&HerdingParams::default(), PhysicsConfig::default(), 0.45, 1e-3, 20);
}

#[test]
fn a_disc_moving_three_diameters_per_substep_stops_at_every_wall() {
    // 0.35 m in one substep against discs 0.11 m across, ending with the centre 1 mm before the
    // wall's face: far beyond rapier's prediction distance, only its CCD can stop the disc.
    // Unstopped it would sink 54 mm; rapier's CCD keeps it within its 5 mm slop.
    let p = HerdingParams { leader_speed: 0.35, ..HerdingParams::default() };
    check_every_wall(&p, PhysicsConfig::new(true, 1), 0.351, 0.01, 20);
}
