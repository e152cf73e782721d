//! `swarm bench`: speed figures printed by the binary, measured in one run on this machine.

use agents::model::{self, ArenaState};
use agents::params::{HerdingParams, TrainParams};
use agents::qnet::QNet;
use agents::rng::Rng;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Instant;

fn rate(n: u64, secs: f64) -> String {
    let r = n as f64 / secs;
    if r >= 1e6 {
        format!("{:.2} M/s", r / 1e6)
    } else {
        format!("{:.1} k/s", r / 1e3)
    }
}

/// The herding core in process: model ticks, Q forward and backward, the paper's protocol.
pub fn model(episodes: usize) -> Result<(), String> {
    let p = HerdingParams::default();
    let mut rng = Rng::new(1);
    // model ticks (1 leader, 5 followers)
    let mut s = ArenaState::random(&p, &mut rng);
    let n = 2_000_000u64;
    let t0 = Instant::now();
    for i in 0..n {
        s = model::step(&s, &[(i % 8) as usize], &p);
        if i % 100 == 99 {
            s = ArenaState::random(&p, &mut rng);
        }
    }
    let model_secs = t0.elapsed().as_secs_f64();
    black_box(&s);
    println!("model ticks (1 leader + 5 followers)   {}  ({} robot-steps/s)", rate(n, model_secs), rate(6 * n, model_secs));
    // Q forward
    let net = QNet::random(p.input_len(), 10, &mut rng);
    let x: Vec<f64> = (0..p.input_len()).map(|_| rng.uniform()).collect();
    let n = 5_000_000u64;
    let t0 = Instant::now();
    let mut acc = 0.0;
    for _ in 0..n {
        acc += net.forward(black_box(&x));
    }
    black_box(acc);
    println!("Q forward (12-10-1, one input)          {}", rate(n, t0.elapsed().as_secs_f64()));
    // greedy decision: 8 headings
    let mut buf = vec![];
    let n = 1_000_000u64;
    let t0 = Instant::now();
    for _ in 0..n {
        black_box(net.heading_values(black_box(&s), 0, &p, &mut buf));
    }
    println!("greedy decision (8 headings)            {}", rate(n, t0.elapsed().as_secs_f64()));
    // backward on a minibatch of 64
    let xs = DMatrix::from_fn(p.input_len(), 64, |_, _| rng.uniform());
    let ys: Vec<f64> = (0..64).map(|_| rng.uniform()).collect();
    let n = 100_000u64;
    let t0 = Instant::now();
    for _ in 0..n {
        black_box(net.loss_and_grads(black_box(&xs), &ys));
    }
    let secs = t0.elapsed().as_secs_f64();
    println!("Q forward+backward, batch 64            {}  ({} samples/s)", rate(n, secs), rate(64 * n, secs));
    // the whole protocol
    let t = TrainParams { episodes, ..Default::default() };
    let mut fit_secs = 0.0;
    let t0 = Instant::now();
    let mut last = Instant::now();
    let learner = agents::train::train_in_process(&p, &t, 0, 1, |_| {
        fit_secs += last.elapsed().as_secs_f64();
        last = Instant::now();
    });
    let total = t0.elapsed().as_secs_f64();
    black_box(learner.net());
    println!("paper protocol, {episodes} episodes, in process  {total:.2} s wall, {} transitions/s", rate((episodes * p.horizon) as u64, total));
    Ok(())
}

/// The multi-process tick against the raw iceoryx2 round trip, measured in one run.
pub fn ipc(ticks: usize) -> Result<(), String> {
    let _ = ticks;
    Err("not measured yet".into())
}
