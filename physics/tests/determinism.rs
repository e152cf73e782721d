//! The same inputs give bit-identical outputs, and a reset arena forgets its past.

mod common;

use agents::model::{ArenaState, HerdingParams, Rng, Vec2};
use physics::{PhysicsConfig, RapierArena};

const LEADERS: usize = 4;
const FOLLOWERS: usize = 60;

fn bits(s: &ArenaState) -> Vec<u64> {
    common::all(s).iter().flat_map(|q| [q[0].to_bits(), q[1].to_bits()]).collect()
}

/// 200 ticks of random commands from a random, overlapping start; every tick's state as bits.
fn run(arena: &mut RapierArena, seed: u64) -> Vec<Vec<u64>> {
    let mut rng = Rng::new(seed);
    let draw = |lo: f64, hi: f64, rng: &mut Rng| -> Vec2 { [rng.range(lo, hi), rng.range(lo, hi) * 2.0 / 3.0] };
    let start = ArenaState {
        leaders: (0..LEADERS).map(|_| draw(0.0, 3.0, &mut rng)).collect(),
        followers: (0..FOLLOWERS).map(|_| draw(1.0, 2.0, &mut rng)).collect(),
    };
    arena.reset(&start);
    let mut out = vec![bits(&arena.state())];
    for _ in 0..200 {
        let v = |rng: &mut Rng| -> Vec2 { [rng.range(-0.2, 0.2), rng.range(-0.2, 0.2)] };
        let lv: Vec<Vec2> = (0..LEADERS).map(|_| v(&mut rng)).collect();
        let fv: Vec<Vec2> = (0..FOLLOWERS).map(|_| v(&mut rng)).collect();
        arena.step(&lv, &fv);
        out.push(bits(&arena.state()));
    }
    out
}

fn check(cfg: PhysicsConfig) {
    let p = HerdingParams::default();
    let mut a = RapierArena::new(&p, cfg, LEADERS, FOLLOWERS);
    let mut b = RapierArena::new(&p, cfg, LEADERS, FOLLOWERS);
    let first = run(&mut a, 9);
    assert_eq!(first, run(&mut b, 9), "{cfg:?}: two fresh arenas differ");
    // `a` now carries another episode's contacts; after its reset it must still match.
    run(&mut a, 10);
    assert_eq!(first, run(&mut a, 9), "{cfg:?}: a reused arena differs from a fresh one");
    assert_ne!(first[0], first[200], "{cfg:?}: nothing moved");
}

#[test]
fn two_runs_with_collisions_are_bit_identical() {
    check(PhysicsConfig::default());
}

#[test]
fn two_runs_without_collisions_are_bit_identical() {
    check(PhysicsConfig::new(false, 10));
}
