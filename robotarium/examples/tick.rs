//! How long the GRITSbot world takes: one waypoint phase and 100 ticks of 1 leader and 5
//! followers, the certificate's QP counted, solved as `rps` solves it and exactly, in the same
//! run (`cargo run --release -p robotarium --example tick`).
use agents::model::{ArenaState, HerdingParams, World};
use robotarium::barrier::Precision;
use robotarium::{UnicycleConfig, UnicycleWorld};
use std::time::Instant;

/// Microseconds per iteration over 4 timed runs (after one warm-up), and the last run's stats.
fn time(precision: Precision) -> (f64, robotarium::UnicycleStats) {
    let p = HerdingParams::default();
    let mut total = 0.0;
    let mut st = None;
    for rep in 0..5 {
        let mut w = UnicycleWorld::new(&p, UnicycleConfig { precision, ..Default::default() });
        let s =
            ArenaState { leaders: vec![[2.6, 1.6]], followers: (0..5).map(|i| [1.0 + 0.12 * i as f64, 0.8 + 0.05 * i as f64]).collect() };
        let t = Instant::now();
        w.reset(&s);
        for k in 0..100 {
            w.step_headings(&[if k < 50 { 5 } else { 4 }], &p);
        }
        if rep > 0 {
            total += t.elapsed().as_secs_f64();
        }
        st = Some(w.stats());
    }
    let st = st.unwrap_or_default();
    (total * 1e6 / 4.0 / st.iterations.max(1) as f64, st)
}

fn main() {
    let (rps, a) = time(Precision::Rps);
    let (exact, b) = time(Precision::Exact);
    println!("certificate as rps solves it: {rps:.1} us per iteration ({} iterations, {} QPs a run)", a.iterations, a.qp_solves);
    println!("certificate solved exactly:   {exact:.1} us per iteration ({} iterations, {} QPs a run)", b.iterations, b.qp_solves);
    println!("rps / exact: {:.2}", rps / exact);
}
