//! With collisions off the physical world reproduces the ideal model (`agents::model::step`)
//! to within 1e-5 m per tick.

mod common;

use agents::model::{follower_velocity, leader_velocity, step, ArenaState, HerdingParams, Rng, HEADINGS};
use common::{all, max_diff};
use physics::{PhysicsConfig, RapierArena};

const POINTS: PhysicsConfig = PhysicsConfig::new(false, 10);

/// The physical tick for the ideal model's inputs: leaders on their headings, followers by eq. 7.
fn physical_tick(arena: &mut RapierArena, s: &ArenaState, headings: &[usize], p: &HerdingParams) -> usize {
    let lv: Vec<_> = headings.iter().map(|&k| leader_velocity(k, p)).collect();
    let fv: Vec<_> = s.followers.iter().map(|&f| follower_velocity(f, &s.leaders, p)).collect();
    arena.step(&lv, &fv).rejected
}

fn params() -> HerdingParams {
    HerdingParams { leaders: 2, followers: 8, ..HerdingParams::default() }
}

fn assert_inside(s: &ArenaState, p: &HerdingParams) {
    for q in all(s) {
        assert!(q[0] >= 0.0 && q[0] <= p.width && q[1] >= 0.0 && q[1] <= p.height, "{q:?} outside");
    }
}

#[test]
fn every_tick_matches_the_ideal_step_after_resync() {
    let p = params();
    let mut worst = 0.0f64;
    let mut wall_hits = 0;
    for seed in 0..5 {
        let mut rng = Rng::new(seed);
        let mut s = ArenaState::random(&p, &mut rng);
        let mut arena = RapierArena::new(&p, POINTS, p.leaders, p.followers);
        for t in 0..100 {
            let headings: Vec<usize> = (0..p.leaders).map(|_| rng.below(HEADINGS)).collect();
            let ideal = step(&s, &headings, &p);
            arena.reset(&s);
            assert_eq!(arena.state(), s, "reset with collisions off keeps the positions exactly");
            assert_eq!(physical_tick(&mut arena, &s, &headings, &p), 0);
            let got = arena.state();
            let d = max_diff(&got, &ideal);
            assert!(d <= 1e-5, "seed {seed} tick {t}: physical differs from ideal by {d}");
            assert_inside(&got, &p);
            worst = worst.max(d);
            // Count leaders the wall rule stopped, to know the walls were exercised.
            wall_hits += s.leaders.iter().zip(&ideal.leaders).filter(|(a, b)| a == b).count();
            s = ideal;
        }
    }
    assert!(worst > 0.0, "rapier's f32 should leave some rounding: is it integrating at all?");
    assert!(wall_hits > 0, "no leader ever met a wall: the test does not exercise the wall rule");
}

#[test]
fn a_free_run_drifts_from_the_ideal_by_at_most_1e5_per_tick() {
    let p = params();
    let mut rng = Rng::new(42);
    let mut ideal = ArenaState::random(&p, &mut rng);
    let mut arena = RapierArena::new(&p, POINTS, p.leaders, p.followers);
    arena.reset(&ideal);
    for t in 1..=100 {
        let headings: Vec<usize> = (0..p.leaders).map(|_| rng.below(HEADINGS)).collect();
        let now = arena.state();
        physical_tick(&mut arena, &now, &headings, &p);
        ideal = step(&ideal, &headings, &p);
        let d = max_diff(&arena.state(), &ideal);
        assert!(d <= 1e-5 * t as f64, "tick {t}: drift {d}");
    }
}

#[test]
fn agents_standing_still_keep_their_positions_bit_for_bit() {
    let p = params();
    let s = ArenaState::random(&p, &mut Rng::new(7));
    let mut arena = RapierArena::new(&p, POINTS, p.leaders, p.followers);
    arena.reset(&s);
    for _ in 0..10 {
        arena.step(&vec![[0.0, 0.0]; p.leaders], &vec![[0.0, 0.0]; p.followers]);
    }
    assert_eq!(arena.state(), s);
}
