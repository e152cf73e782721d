//! With collisions on, 64 discs driven into each other, every wall and every corner never
//! overlap and never leave the arena.

mod common;

use agents::model::{ArenaState, HerdingParams, Rng, Vec2};
use common::{all, assert_valid_discs, dist};
use physics::{PhysicsConfig, RapierArena};
use std::time::Instant;

const LEADERS: usize = 8;
const FOLLOWERS: usize = 56;

/// Disc `k`'s target in phase `phase`: the four corners, the four wall midpoints and the centre,
/// rotating every phase so that every disc visits several of them.
fn target(k: usize, phase: usize, p: &HerdingParams) -> Vec2 {
    let (w, h) = (p.width, p.height);
    let spots = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h], [0.5 * w, 0.0], [w, 0.5 * h], [0.5 * w, h], [0.0, 0.5 * h], [0.5 * w, 0.5 * h]];
    spots[(k + phase) % spots.len()]
}

/// A command far above every cap, straight at the target.
fn hard_towards(from: Vec2, to: Vec2) -> Vec2 {
    let d = [to[0] - from[0], to[1] - from[1]];
    let n = d[0].hypot(d[1]).max(1e-9);
    [10.0 * d[0] / n, 10.0 * d[1] / n]
}

fn commands(s: &ArenaState, phase: usize, p: &HerdingParams) -> (Vec<Vec2>, Vec<Vec2>) {
    let q = all(s);
    let mut v: Vec<Vec2> = q.iter().enumerate().map(|(k, &x)| hard_towards(x, target(k, phase, p))).collect();
    let fv = v.split_off(LEADERS);
    (v, fv)
}

/// Runs 200 ticks, checking the invariants after every one; returns the largest correction.
fn crowd(p: &HerdingParams, cfg: PhysicsConfig) -> f64 {
    let mut rng = Rng::new(5);
    // Every disc starts in the middle third of the arena: many start overlapping.
    let mut draw = || [rng.range(1.0, 2.0), rng.range(0.67, 1.33)];
    let start = ArenaState { leaders: (0..LEADERS).map(|_| draw()).collect(), followers: (0..FOLLOWERS).map(|_| draw()).collect() };
    let mut arena = RapierArena::new(p, cfg, LEADERS, FOLLOWERS);
    arena.reset(&start);
    assert_valid_discs(&arena.state(), p, "after reset");
    let mut worst = 0.0f64;
    let mut reached = 0;
    for t in 0..200 {
        let s = arena.state();
        let phase = t / 40;
        let (lv, fv) = commands(&s, phase, p);
        let report = arena.step(&lv, &fv);
        assert_eq!(report.rejected, 0);
        worst = worst.max(report.max_correction);
        let s = arena.state();
        assert_valid_discs(&s, p, &format!("tick {t}"));
        if t % 40 == 39 {
            // Discs aimed at a corner or wall should have got there (or be jammed in the pile).
            reached += all(&s).iter().enumerate().filter(|&(k, &x)| dist(x, target(k, phase, p)) < 0.3).count();
        }
    }
    assert!(reached >= 64, "the discs hardly reached their targets ({reached}): are they moving?");
    println!("{cfg:?}: {reached} arrivals, largest correction {worst:.1e} m");
    worst
}

#[test]
fn discs_at_spec_speeds_never_overlap_or_leave() {
    let p = HerdingParams::default();
    let worst = crowd(&p, PhysicsConfig::default());
    // Rapier's soft contacts, not the correction pass, should do the work.
    assert!(worst < 5e-3, "the correction pass moved a disc by {worst} m");
}

#[test]
fn discs_at_ten_times_the_speeds_with_one_substep_never_overlap_or_leave() {
    // 0.1 m per substep, nearly a diameter: discs meeting head-on can pass through each other
    // within rapier; the correction pass must still leave no overlap.
    let p = HerdingParams { leader_speed: 1.0, follower_speed_factor: 1.0, dt: 0.1, ..HerdingParams::default() };
    crowd(&p, PhysicsConfig::new(true, 1));
}

#[test]
fn reset_separates_a_start_where_every_disc_is_at_one_point() {
    let p = HerdingParams::default();
    let mut arena = RapierArena::new(&p, PhysicsConfig::default(), LEADERS, FOLLOWERS);
    arena.reset(&ArenaState { leaders: vec![[3.0, 2.0]; LEADERS], followers: vec![[3.0, 2.0]; FOLLOWERS] });
    assert_valid_discs(&arena.state(), &p, "after reset");
}

/// Time per tick for 64 discs, collisions on, default substeps: driven into piles (the worst
/// case) and wandering at the model's speeds (few contacts). Run with
/// `cargo test --release -p physics --test collisions -- --ignored --nocapture`.
#[test]
#[ignore]
fn time_per_tick_64_discs() {
    let p = HerdingParams::default();
    let mut rng = Rng::new(1);
    let mut draw = || [rng.range(0.2, 2.8), rng.range(0.2, 1.8)];
    let start = ArenaState { leaders: (0..LEADERS).map(|_| draw()).collect(), followers: (0..FOLLOWERS).map(|_| draw()).collect() };
    let ticks = 1000;
    for piles in [true, false] {
        let mut arena = RapierArena::new(&p, PhysicsConfig::default(), LEADERS, FOLLOWERS);
        arena.reset(&start);
        let mut rng = Rng::new(2);
        let mut worst = 0.0f64;
        let t0 = Instant::now();
        for t in 0..ticks {
            let (lv, fv) = if piles {
                commands(&arena.state(), t / 100, &p)
            } else {
                let mut v = || {
                    let a = rng.range(0.0, std::f64::consts::TAU);
                    [0.1 * a.cos(), 0.1 * a.sin()]
                };
                ((0..LEADERS).map(|_| v()).collect(), (0..FOLLOWERS).map(|_| v()).collect())
            };
            worst = worst.max(arena.step(&lv, &fv).max_correction);
        }
        let per_tick = t0.elapsed().as_secs_f64() / ticks as f64;
        let what = if piles { "driven into piles" } else { "wandering" };
        println!("64 discs {what}: {:.0} us per tick (10 substeps), largest correction {worst:.1e} m", per_tick * 1e6);
    }
}
