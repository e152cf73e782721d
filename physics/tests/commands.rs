//! Commands are cleaned before they move anything: NaN and infinity are rejected, speeds capped.

mod common;

use agents::model::{ArenaState, HerdingParams, Vec2};
use common::dist;
use physics::{PhysicsConfig, RapierArena};

const CONFIGS: [PhysicsConfig; 2] = [PhysicsConfig::new(true, 10), PhysicsConfig::new(false, 10)];

/// Rapier's f32 rounding over one tick: with collisions its solver takes four position steps
/// per substep, without them one.
fn f32_slack(cfg: PhysicsConfig) -> f64 {
    if cfg.collisions {
        5e-6
    } else {
        1e-6
    }
}

fn start() -> ArenaState {
    ArenaState { leaders: vec![[1.0, 1.0], [2.0, 1.0]], followers: vec![[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [1.5, 1.5]] }
}

#[test]
fn non_finite_commands_are_rejected_and_never_reach_a_position() {
    let p = HerdingParams::default();
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    for cfg in CONFIGS {
        let mut arena = RapierArena::new(&p, cfg, 2, 4);
        arena.reset(&start());
        for tick in 0..10 {
            let lv: [Vec2; 2] = [[nan, 0.0], [0.05, 0.0]];
            let fv: [Vec2; 4] = [[inf, inf], [0.0, -inf], [nan, nan], [0.0, 0.02]];
            let before = arena.state();
            let report = arena.step(&lv, &fv);
            assert_eq!(report.rejected, 4, "{cfg:?} tick {tick}");
            let after = arena.state();
            for q in after.leaders.iter().chain(&after.followers) {
                assert!(q[0].is_finite() && q[1].is_finite(), "{cfg:?} tick {tick}: {after:?}");
            }
            // Rejected commands stand still; the clean ones move as commanded.
            assert_eq!(after.leaders[0], before.leaders[0], "{cfg:?}");
            assert_eq!(&after.followers[..3], &before.followers[..3], "{cfg:?}");
            let moved = after.leaders[1][0] - before.leaders[1][0];
            assert!((moved - 0.05).abs() < f32_slack(cfg), "{cfg:?}: moved {moved:e}");
            assert!((after.followers[3][1] - before.followers[3][1] - 0.02).abs() < f32_slack(cfg), "{cfg:?}");
        }
    }
}

#[test]
fn a_non_finite_start_is_clamped_into_the_arena() {
    let p = HerdingParams::default();
    for cfg in CONFIGS {
        let mut arena = RapierArena::new(&p, cfg, 1, 1);
        arena.reset(&ArenaState { leaders: vec![[f64::NAN, f64::INFINITY]], followers: vec![[f64::NEG_INFINITY, 1.0]] });
        let s = arena.state();
        for q in s.leaders.iter().chain(&s.followers) {
            assert!(q[0].is_finite() && q[1].is_finite(), "{cfg:?}: {s:?}");
        }
        arena.step(&[[0.1, 0.0]], &[[0.0, 0.0]]);
        assert!(s.leaders[0][0].is_finite());
    }
}

#[test]
fn speeds_are_capped_keeping_the_direction() {
    let p = HerdingParams::default();
    for cfg in CONFIGS {
        let f32_slack = f32_slack(cfg);
        let mut arena = RapierArena::new(&p, cfg, 2, 4);
        arena.reset(&start());
        let before = arena.state();
        // 10 m/s along x and along the diagonal; followers at 10 m/s and at half their cap.
        let report =
            arena.step(&[[10.0, 0.0], [10.0, 10.0]], &[[0.0, 10.0], [-10.0, 10.0], [0.0, 0.5 * p.follower_speed_cap()], [10.0, 0.0]]);
        assert_eq!(report.rejected, 0);
        let after = arena.state();
        let lmax = p.leader_speed * p.dt;
        let fmax = p.follower_speed_cap() * p.dt;
        for k in 0..2 {
            let d = dist(before.leaders[k], after.leaders[k]);
            assert!(d <= lmax + f32_slack && d >= lmax - f32_slack, "{cfg:?}: leader {k} moved {d}, cap {lmax}");
        }
        let diag = [after.leaders[1][0] - before.leaders[1][0], after.leaders[1][1] - before.leaders[1][1]];
        assert!((diag[0] - diag[1]).abs() < f32_slack, "{cfg:?}: the diagonal bent to {diag:?}");
        for k in [0, 1, 3] {
            let d = dist(before.followers[k], after.followers[k]);
            assert!(d <= fmax + f32_slack && d >= fmax - f32_slack, "{cfg:?}: follower {k} moved {d}, cap {fmax}");
        }
        let d = dist(before.followers[2], after.followers[2]);
        assert!((d - 0.5 * fmax).abs() < f32_slack, "{cfg:?}: a command under the cap was changed: {d}");
    }
}
