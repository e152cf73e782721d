use agents::model::ArenaState;
use agents::params::HerdingParams;
use physics::{PhysicsConfig, RapierArena};

#[test]
fn probe() {
    let p = HerdingParams::default();
    let sub: u32 = std::env::var("PROBE_SUB").map(|v| v.parse().unwrap()).unwrap_or(10);
    let mut arena = RapierArena::new(&p, PhysicsConfig { collisions: true, substeps: sub }, 1, 1);
    arena.reset(&ArenaState { leaders: vec![[1.0, 1.0]], followers: vec![[1.5, 1.0]] });
    let mut out = vec![];
    for _ in 0..8 {
        let c = arena.step(&[[0.1, 0.0]], &[[-0.05, 0.0]]).max_correction;
        out.push(format!("{c:.1e}"));
    }
    // wall
    let mut a2 = RapierArena::new(&p, PhysicsConfig { collisions: true, substeps: sub }, 1, 1);
    a2.reset(&ArenaState { leaders: vec![[2.5, 1.0]], followers: vec![[0.5, 1.0]] });
    let mut w = vec![];
    for _ in 0..8 { let c = a2.step(&[[0.0, 0.0]], &[[-0.05, 0.0]]).max_correction; w.push(format!("{c:.1e}")); }
    println!("pair {} | wall {}", out.join(" "), w.join(" "));
}
