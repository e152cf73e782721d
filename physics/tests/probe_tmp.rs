use agents::model::ArenaState;
use agents::params::HerdingParams;
use agents::rng::Rng;
use physics::{PhysicsConfig, RapierArena};

#[test]
fn probe() {
    let p = HerdingParams::default();
    let mut rng = Rng::new(1);
    let mut draw = || [rng.range(0.2, 2.8), rng.range(0.2, 1.8)];
    let start = ArenaState { leaders: (0..8).map(|_| draw()).collect(), followers: (0..56).map(|_| draw()).collect() };
    let mut arena = RapierArena::new(&p, PhysicsConfig::default(), 8, 56);
    arena.reset(&start);
    let mut rng = Rng::new(2);
    let mut hist = [0usize; 8];
    for t in 0..1000 {
        let before = arena.state();
        let mut v = || { let a = rng.range(0.0, std::f64::consts::TAU); [0.1 * a.cos(), 0.1 * a.sin()] };
        let lv: Vec<_> = (0..8).map(|_| v()).collect();
        let fv: Vec<_> = (0..56).map(|_| v()).collect();
        let c = arena.step(&lv, &fv).max_correction;
        let b = if c == 0.0 { 0 } else { ((c.log10() + 8.0).max(1.0) as usize).min(7) };
        hist[b] += 1;
        if c > 2e-3 {
            let q: Vec<_> = before.leaders.iter().chain(&before.followers).copied().collect();
            let after = arena.state();
            let a: Vec<_> = after.leaders.iter().chain(&after.followers).copied().collect();
            let allv: Vec<_> = lv.iter().chain(&fv).copied().collect();
            // discs moved by more than the cap
            for k in 0..64 {
                let d = ((a[k][0]-q[k][0]).powi(2)+(a[k][1]-q[k][1]).powi(2)).sqrt();
                if d > 0.1 + 1e-3 || d < 0.0 { println!("t {t} disc {k} moved {d}"); }
            }
            // neighbours
            for i in 0..64 { for j in i+1..64 { let d = ((q[i][0]-q[j][0]).powi(2)+(q[i][1]-q[j][1]).powi(2)).sqrt(); if d < 0.2 { println!("t {t} c {c:.2e}: pair {i} {j} start dist {d:.4} at {:?} {:?} v {:?} {:?}", q[i], q[j], allv[i], allv[j]); } } }
            for i in 0..64 { if q[i][0] < 0.16 || q[i][0] > 2.84 || q[i][1] < 0.16 || q[i][1] > 1.84 { println!("t {t} near wall {i} {:?} v {:?}", q[i], allv[i]); } }
        }
    }
    println!("hist (0, <1e-7, 1e-7.., ..1e-1): {hist:?}");
}
