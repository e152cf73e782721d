//! The herding core in process: model ticks, the Q-networks' fits against their references and
//! the machine's FMA peak, the paper's protocol.

use super::rate;
use agents::model::{self, ArenaState, HerdingParams, Rng, TrainParams};
use agents::nets::QNet;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Instant;

/// The herding core in process: model ticks, Q forward and backward, the paper's protocol.
pub fn model(episodes: usize) -> anyhow::Result<()> {
    // long: one measurement after another, each printed as it is taken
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
    // backward on a minibatch of 64: the f64 reference (nalgebra) and the f32 batch kernel the
    // paper's learner fits with, interleaved in rounds so that both meet the same load
    let xs = DMatrix::from_fn(p.input_len(), 64, |_, _| rng.uniform());
    let ys: Vec<f64> = (0..64).map(|_| rng.uniform()).collect();
    let xs32: Vec<f32> = (0..p.input_len()).flat_map(|i| (0..64).map(move |j| (i, j))).map(|(i, j)| xs[(i, j)] as f32).collect();
    let ys32: Vec<f32> = ys.iter().map(|&y| y as f32).collect();
    let mut fast = net.to_mlp32();
    let (mut reference, mut batched) = ((0u64, 0.0), (0u64, 0.0));
    for _ in 0..8 {
        let t0 = Instant::now();
        for _ in 0..10_000 {
            black_box(net.loss_and_grads(black_box(&xs), &ys));
        }
        reference = (reference.0 + 10_000, reference.1 + t0.elapsed().as_secs_f64());
        let t0 = Instant::now();
        for _ in 0..100_000 {
            black_box(fast.loss_and_grads(black_box(&xs32), &ys32).0);
        }
        batched = (batched.0 + 100_000, batched.1 + t0.elapsed().as_secs_f64());
    }
    let per = |(n, secs): (u64, f64)| 64.0 * n as f64 / secs;
    let flops = 6.0 * (p.input_len() * 10 + 10) as f64;
    println!("Q forward+backward, batch 64, f64 reference  {} samples/s", rate(64 * reference.0, reference.1));
    println!(
        "Q forward+backward, batch 64, f32 kernel ({:?})  {} samples/s, {:.1} x the reference, {:.1} GFLOP/s ({flops:.0} FLOP per sample)",
        fast.kernel(),
        rate(64 * batched.0, batched.1),
        per(batched) / per(reference),
        per(batched) * flops / 1e9
    );
    set_network_fit(&p, &mut rng);
    // the whole protocol
    let t = TrainParams { episodes, ..TrainParams::paper() };
    let t0 = Instant::now();
    let learner = agents::learn::train_in_process(&p, &t, 0, 1, |_| {});
    let total = t0.elapsed().as_secs_f64();
    black_box(learner.net());
    println!(
        "paper protocol, {episodes} episodes, in process  {total:.2} s wall, {} transitions/s",
        rate((episodes * p.horizon) as u64, total)
    );
    // where the time goes: the same protocol without its fits is episodes + decisions only
    // (its exploration acts on the initial weights, so the greedy share is about the same)
    let t_nofit = TrainParams { episodes, fit_steps: 0, ..TrainParams::paper() };
    let t0 = Instant::now();
    black_box(agents::learn::train_in_process(&p, &t_nofit, 0, 1, |_| {}).samples());
    let sim = t0.elapsed().as_secs_f64();
    println!(
        "  of which episodes, greedy decisions, labels  {sim:.2} s; fitting ({} minibatch updates of 64)  {:.2} s",
        episodes * t.fit_steps,
        total - sim
    );
    Ok(())
}

/// The learner's set network: minibatch updates of the default size from a filled replay, in
/// samples/s and FLOP/s, next to this core's measured FMA peak; then the default protocol.
fn set_network_fit(p: &HerdingParams, rng: &mut Rng) {
    use agents::learn::DeepQ;
    use agents::nets::SetNet;
    let t = TrainParams { fit_steps: 500, ..TrainParams::default() };
    let net = SetNet::random(t.embed, t.hidden, rng);
    let flops = net.update_flops(p.followers);
    let mut q = DeepQ::new(net, p, &t);
    for e in 0..200 {
        let mut s = agents::learn::train_start(p, &t, 1, e);
        let (mut inputs, mut actions, mut rewards) = (vec![], vec![], vec![]);
        for _ in 0..p.horizon {
            let k = rng.below(8);
            let next = model::step(&s, &[k], p);
            inputs.push(agents::learn::q_input(&s, false, p));
            actions.push(k);
            rewards.push(agents::learn::shaped_reward(&s, &next, p, &t));
            s = next;
        }
        q.add_episode(0, &inputs, &actions, &rewards, &t);
    }
    q.fit(p, &t, 0, rng); // warm
    let rounds = 6;
    let t0 = Instant::now();
    for _ in 0..rounds {
        black_box(q.fit(p, &t, 0, rng));
    }
    let secs = t0.elapsed().as_secs_f64();
    let samples = (rounds * t.fit_steps * t.batch) as f64 / secs;
    let gflops = samples * flops / 1e9;
    let (avx2, avx512) = agents::kernels::peak::fma_peak_gflops(0.5);
    let peak = avx512.unwrap_or(avx2).max(avx2);
    println!(
        "set network fit ({}-{}-{}, {} followers, batch {})  {:.3} M samples/s, {gflops:.1} GFLOP/s ({:.0} kFLOP per sample: 3 forward + 1 backward)",
        agents::nets::FOLLOWER_FEATURES,
        t.embed,
        t.hidden,
        p.followers,
        t.batch,
        samples / 1e6,
        flops / 1e3
    );
    println!(
        "  this core's f32 FMA peak: {avx2:.1} GFLOP/s (AVX2), {}; the fit runs at {:.1} % of {peak:.1}",
        avx512.map(|g| format!("{g:.1} GFLOP/s (AVX-512)")).unwrap_or_else(|| "no AVX-512".into()),
        100.0 * gflops / peak
    );
    let t = TrainParams::default();
    let t0 = Instant::now();
    let learner = agents::learn::train_in_process(p, &t, 0, 1, |_| {});
    black_box(learner.model());
    println!("default protocol, {} episodes, in process  {:.2} s wall", t.episodes, t0.elapsed().as_secs_f64());
}
