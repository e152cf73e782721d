//! How long one tick of the rapier world takes: 20 episodes of 100 ticks (a reset to a random
//! start, then leaders on random headings held 10 ticks and followers on eq. 7), collisions on,
//! 10 substeps, for 1 leader + 5 followers and 2 leaders + 10 followers
//! (`cargo run --release -p physics --example step`; `-- REPS` repeats each run, best kept;
//! `-- REPS L F` times L leaders + F followers only; `STEP_CONFIG=SUBSTEPS,SOLVER_ITERATIONS` in
//! the environment times that configuration instead, e.g. `STEP_CONFIG=4,1`).
//!
//! `-- --dump FILE` instead writes every robot's f64 position bits after every tick of a fixed
//! set of runs (both team sizes and a crowded 4 + 60, three starts each on one reused arena;
//! collisions on and off at 10 substeps, on at 1 and at 3) to FILE, one tick a line: two builds
//! that write equal files move every robot bit for bit alike.
use agents::model::{follower_velocity, leader_velocity, ArenaState, HerdingParams, Rng, Vec2, HEADINGS};
use physics::{PhysicsConfig, RapierArena};
use std::fmt::Write as _;
use std::time::Instant;

const EPISODES: usize = 20;
const TICKS: usize = 100;

/// The parameters of a team of `leaders` + `followers`.
fn team(leaders: usize, followers: usize) -> HerdingParams {
    HerdingParams { leaders, followers, ..HerdingParams::default() }
}

/// Plays `episodes` episodes on `arena`, calling `each` after every tick; returns the seconds
/// spent in resets and in ticks.
fn play(arena: &mut RapierArena, p: &HerdingParams, seed: u64, episodes: usize, mut each: impl FnMut(&RapierArena)) -> (f64, f64) {
    let mut rng = Rng::new(seed);
    let (mut reset_s, mut tick_s) = (0.0, 0.0);
    let mut headings = vec![0; p.leaders];
    let (mut lv, mut fv): (Vec<Vec2>, Vec<Vec2>) = (Vec::new(), Vec::new());
    let mut s = arena.state();
    for _ in 0..episodes {
        let start = ArenaState::random(p, &mut rng);
        let t = Instant::now();
        arena.reset(&start);
        reset_s += t.elapsed().as_secs_f64();
        arena.write_state(&mut s);
        for k in 0..TICKS {
            if k % 10 == 0 {
                headings.iter_mut().for_each(|h| *h = rng.below(HEADINGS));
            }
            lv.clear();
            lv.extend(headings.iter().map(|&h| leader_velocity(h, p)));
            fv.clear();
            fv.extend(s.followers.iter().map(|&f| follower_velocity(f, &s.leaders, p)));
            let t = Instant::now();
            arena.step(&lv, &fv);
            tick_s += t.elapsed().as_secs_f64();
            arena.write_state(&mut s);
            each(arena);
        }
    }
    (reset_s, tick_s)
}

/// The crowded case of tests/determinism.rs: random velocities up to 0.2 m/s per axis, far
/// above the caps, from starts where discs overlap.
fn play_crowded(arena: &mut RapierArena, seed: u64, mut each: impl FnMut(&RapierArena)) {
    let mut rng = Rng::new(seed);
    let (l, f) = (arena.leaders(), arena.followers());
    let draw = |lo: f64, hi: f64, rng: &mut Rng| -> Vec2 { [rng.range(lo, hi), rng.range(lo, hi) * 2.0 / 3.0] };
    let start = ArenaState {
        leaders: (0..l).map(|_| draw(0.0, 3.0, &mut rng)).collect(),
        followers: (0..f).map(|_| draw(1.0, 2.0, &mut rng)).collect(),
    };
    arena.reset(&start);
    for _ in 0..TICKS {
        let v = |rng: &mut Rng| -> Vec2 { [rng.range(-0.2, 0.2), rng.range(-0.2, 0.2)] };
        let lv: Vec<Vec2> = (0..l).map(|_| v(&mut rng)).collect();
        let fv: Vec<Vec2> = (0..f).map(|_| v(&mut rng)).collect();
        arena.step(&lv, &fv);
        each(arena);
    }
}

fn line(arena: &RapierArena, out: &mut String) {
    let s = arena.state();
    for q in s.leaders.iter().chain(&s.followers) {
        let _ = write!(out, "{:016x} {:016x} ", q[0].to_bits(), q[1].to_bits());
    }
    out.push('\n');
}

fn dump(path: &str) {
    let mut out = String::new();
    for (collisions, substeps) in [(true, 10), (false, 10), (true, 1), (true, 3)] {
        let cfg = PhysicsConfig::new(collisions, substeps);
        for (l, f) in [(1, 5), (2, 10)] {
            let p = team(l, f);
            let mut arena = RapierArena::new(&p, cfg, l, f);
            play(&mut arena, &p, 1, 3, |a| line(a, &mut out));
        }
        let mut arena = RapierArena::new(&HerdingParams::default(), cfg, 4, 60);
        for seed in [9, 10, 11] {
            play_crowded(&mut arena, seed, |a| line(a, &mut out));
        }
    }
    std::fs::write(path, out).expect("write the dump");
    println!("wrote {path}");
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--dump") {
        dump(args.get(1).expect("--dump FILE"));
        return;
    }
    let reps: usize = args.first().map_or(3, |a| a.parse().expect("REPS"));
    let teams = match &args[..] {
        [_, l, f] => vec![(l.parse().expect("LEADERS"), f.parse().expect("FOLLOWERS"))],
        _ => vec![(1, 5), (2, 10)],
    };
    let cfg = match std::env::var("STEP_CONFIG") {
        Ok(v) => {
            let (a, b) = v.split_once(',').expect("STEP_CONFIG=SUBSTEPS,SOLVER_ITERATIONS");
            PhysicsConfig {
                solver_iterations: b.parse().expect("SOLVER_ITERATIONS"),
                ..PhysicsConfig::new(true, a.parse().expect("SUBSTEPS"))
            }
        }
        Err(_) => PhysicsConfig::default(),
    };
    for (l, f) in teams {
        let p = team(l, f);
        let (mut best_tick, mut best_reset) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..reps.max(1) {
            let mut arena = RapierArena::new(&p, cfg, l, f);
            let (reset_s, tick_s) = play(&mut arena, &p, 7, EPISODES, |_| {});
            best_tick = best_tick.min(tick_s);
            best_reset = best_reset.min(reset_s);
        }
        let ticks = (EPISODES * TICKS) as f64;
        let per_tick = best_tick * 1e6 / ticks;
        println!(
            "{l} leader(s) + {f:2} followers: {per_tick:7.1} us per tick, {:6.2} us per substep, {:6.1} us per reset ({} ticks, {} substeps, best of {reps})",
            per_tick / f64::from(cfg.substeps),
            best_reset * 1e6 / EPISODES as f64,
            EPISODES * TICKS,
            cfg.substeps,
        );
    }
}
