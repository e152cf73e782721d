//! How long the GRITSbot world takes: one waypoint phase and 100 ticks of 1 leader and 5
//! followers, the certificate's QP counted (`cargo run --release -p robotarium --example tick`).
use agents::model::{ArenaState, HerdingParams, World};
use robotarium::{UnicycleConfig, UnicycleWorld};
use std::time::Instant;
fn main() {
    let p = HerdingParams::default();
    let mut total = 0.0;
    let mut st = None;
    for rep in 0..5 {
        let mut w = UnicycleWorld::new(&p, UnicycleConfig::default());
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
    let st = st.unwrap();
    println!("{:.1} us per iteration ({} iterations, {} QPs a run)", total * 1e6 / 4.0 / st.iterations as f64, st.iterations, st.qp_solves);
}
