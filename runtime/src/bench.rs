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
    // backward on a minibatch of 64: the f64 reference (nalgebra) and the f32 batch kernel the
    // paper's learner fits with, interleaved in rounds so that both meet the same load
    let xs = DMatrix::from_fn(p.input_len(), 64, |_, _| rng.uniform());
    let ys: Vec<f64> = (0..64).map(|_| rng.uniform()).collect();
    let xs32: Vec<f32> = (0..p.input_len()).flat_map(|i| (0..64).map(move |j| (i, j))).map(|(i, j)| xs[(i, j)] as f32).collect();
    let ys32: Vec<f32> = ys.iter().map(|&y| y as f32).collect();
    let mut fast = agents::mlp32::Mlp32Batch::from_qnet(&net);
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
    let learner = agents::train::train_in_process(&p, &t, 0, 1, |_| {});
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
    black_box(agents::train::train_in_process(&p, &t_nofit, 0, 1, |_| {}).samples());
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
    use agents::dqn::DeepQ;
    use agents::setnet::SetNet;
    let t = TrainParams { fit_steps: 500, ..TrainParams::default() };
    let net = SetNet::random(t.embed, t.hidden, rng);
    let flops = net.update_flops(p.followers);
    let mut q = DeepQ::new(net, p, &t);
    for e in 0..200 {
        let mut s = agents::train::train_start(p, &t, 1, e);
        let (mut inputs, mut actions, mut rewards) = (vec![], vec![], vec![]);
        for _ in 0..p.horizon {
            let k = rng.below(8);
            let next = model::step(&s, &[k], p);
            inputs.push(agents::train::q_input(&s, false, p));
            actions.push(k);
            rewards.push(agents::dqn::shaped_reward(&s, &next, p, &t));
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
    let (avx2, avx512) = agents::peak::fma_peak_gflops(0.5);
    let peak = avx512.unwrap_or(avx2).max(avx2);
    println!(
        "set network fit ({}-{}-{}, {} followers, batch {})  {:.3} M samples/s, {gflops:.1} GFLOP/s ({:.0} kFLOP per sample: 3 forward + 1 backward)",
        agents::setnet::FOLLOWER_FEATURES,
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
    let learner = agents::train::train_in_process(p, &t, 0, 1, |_| {});
    black_box(learner.model());
    println!("default protocol, {} episodes, in process  {:.2} s wall", t.episodes, t0.elapsed().as_secs_f64());
}

/// The echo side of the raw round trip: answers every state with a command, no work done.
pub fn echo(ns: &crate::ipc::Namespace, names: &crate::ipc::ServiceNames) -> Result<(), String> {
    use crate::msg::{Command, FLAG_STOP, HELLO_TICK};
    let node = ns.node("echo").map_err(|e| e.to_string())?;
    let ports = crate::ipc::robot_ports(&node, names, 0, 1, std::time::Duration::from_secs(10)).map_err(|e| e.to_string())?;
    let send = |c: Command| -> Result<(), String> { ports.send(&c).map_err(|e| e.to_string()) };
    send(Command::new(0, HELLO_TICK, 0))?;
    loop {
        ports.state_ev.timed_wait(|_| {}, std::time::Duration::from_millis(200)).map_err(|e| format!("{e:?}"))?;
        if crate::ipc::terminated(&node) {
            return Ok(());
        }
        while let Some(s) = ports.state.receive().map_err(|e| format!("{e:?}"))? {
            let h = *s.user_header();
            if h.flags & FLAG_STOP != 0 {
                return Ok(());
            }
            send(Command::new(0, h.tick, 1))?;
        }
    }
}

fn raw_round_trip(exe: &std::path::Path, rounds: usize) -> Result<crate::world::Percentiles, String> {
    use crate::ipc::{Capacity, Namespace, ServiceNames};
    use crate::msg::{Pose, StateHeader, FLAG_STOP, HELLO_TICK, MSG_VERSION};
    use std::time::Duration;
    let tag = Namespace::fresh_tag();
    let ns = Namespace::new(&tag).map_err(|e| e.to_string())?;
    let names = ServiceNames::new(format!("swarm/bench-{tag}"));
    let node = ns.node("ping").map_err(|e| e.to_string())?;
    let ports =
        crate::ipc::world_ports(&node, &names, Capacity { robots: 1, poses: 6, arenas: 1, leaders: 1 }).map_err(|e| e.to_string())?;
    let mut child = std::process::Command::new(exe)
        .args(["echo", "--run-dir", ".", "--ns", &tag, "--prefix", &names.prefix])
        .spawn()
        .map_err(|e| format!("cannot start the echo process: {e}"))?;
    let wait_for = |tick: u64| -> Result<(), String> {
        loop {
            ports.cmd_ev.timed_wait(|_| {}, Duration::from_secs(5)).map_err(|e| format!("{e:?}"))?;
            while let Some(c) = ports.cmd[0].receive().map_err(|e| format!("{e:?}"))? {
                if c.user_header().tick == tick {
                    return Ok(());
                }
            }
        }
    };
    wait_for(HELLO_TICK)?;
    let publish = |tick: u64, flags: u32| -> Result<(), String> {
        let mut s = ports.state.loan_slice_uninit(6).map_err(|e| format!("{e:?}"))?;
        *s.user_header_mut() = StateHeader { version: MSG_VERSION, flags, tick, arenas: 1, leaders: 1, followers: 5, ..Default::default() };
        s.write_from_fn(|i| Pose { x: i as f64, y: 0.0 }).send().map_err(|e| format!("{e:?}"))?;
        ports.state_ev.notify().map_err(|e| format!("{e:?}"))?;
        Ok(())
    };
    let mut samples = Vec::with_capacity(rounds);
    for tick in 0..rounds as u64 {
        let t0 = Instant::now();
        publish(tick, 0)?;
        wait_for(tick)?;
        samples.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    publish(rounds as u64, FLAG_STOP)?;
    let _ = child.wait();
    drop(ports);
    drop(node);
    let _ = ns.remove_all();
    Ok(crate::world::Percentiles::of(&mut samples))
}

fn runtime_tick(exe: &std::path::Path, arenas: usize, ticks: usize) -> Result<crate::supervisor::Summary, String> {
    let mut s = crate::scenario::Scenario { name: format!("bench-b{arenas}"), ..Default::default() };
    s.run.policy = agents::policy::PolicySpec::Drive;
    s.run.arenas = arenas;
    s.run.episodes = ticks.div_ceil(s.herding.horizon).max(1);
    s.run.record = false;
    Ok(supervised(exe, s, &format!("tick-{arenas}"), |_| Ok(()))?.0)
}

/// The same work as a run's tick, in one process: B rapier arenas, the drive policy, eq. 7.
fn in_process_world(arenas: usize, ticks: usize) -> f64 {
    use agents::policy::Policy;
    let p = HerdingParams::default();
    let mut worlds: Vec<physics::RapierArena> =
        (0..arenas).map(|_| physics::RapierArena::new(&p, physics::PhysicsConfig::default(), 1, 5)).collect();
    let mut states: Vec<ArenaState> = (0..arenas as u64).map(|a| agents::eval::eval_start(&p, 0, a)).collect();
    for (w, s) in worlds.iter_mut().zip(&mut states) {
        w.reset(s);
        *s = w.state();
    }
    let mut drive = agents::policy::Drive::new(p.clone());
    let mut rng = Rng::new(0);
    let t0 = Instant::now();
    for t in 0..ticks {
        for (w, s) in worlds.iter_mut().zip(&mut states) {
            if t % p.horizon == 0 {
                w.reset(s);
            }
            let k = drive.heading(s, 0, &mut rng);
            let lv = [model::leader_velocity(k, &p)];
            let fv: Vec<[f64; 2]> = s.followers.iter().map(|&f| model::follower_velocity(f, &s.leaders, &p)).collect();
            w.step(&lv, &fv);
            *s = w.state();
        }
    }
    black_box(&states);
    (ticks * arenas * 6) as f64 / t0.elapsed().as_secs_f64()
}

/// The multi-process tick against the raw iceoryx2 round trip, measured in one run.
pub fn ipc(ticks: usize) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let raw = raw_round_trip(&exe, ticks)?;
    println!("raw iceoryx2 round trip, 2 processes, event-driven: p50 {:.1} us, p99 {:.1} us ({} rounds)", raw.p50, raw.p99, raw.count);
    // the in-process reference: the same model work on one core
    let p = HerdingParams::default();
    let mut rng = Rng::new(1);
    let mut s = ArenaState::random(&p, &mut rng);
    let n = 1_000_000u64;
    let t0 = Instant::now();
    for i in 0..n {
        s = model::step(&s, &[(i % 8) as usize], &p);
    }
    black_box(&s);
    let inproc = 6.0 * n as f64 / t0.elapsed().as_secs_f64();
    println!("in-process ideal model, one core: {:.2} M robot-steps/s", inproc / 1e6);
    let inproc_world = in_process_world(32, ticks.min(500));
    println!("in-process rapier world + drive + followers, B = 32, one core: {:.0} robot-steps/s", inproc_world);
    println!("| config | tick p50 (us) | tick p99 (us) | p50 / raw p50 | robot-steps/s | vs in-process |");
    println!("|---|---|---|---|---|---|");
    let mut rows = vec![];
    for arenas in [1usize, 4, 32] {
        let sm = runtime_tick(&exe, arenas, ticks)?;
        let steps = (sm.ticks as f64) * 6.0 * arenas as f64;
        let per_s = steps / (sm.tick_total_us.p50 * sm.ticks as f64 / 1e6);
        let rate_wall = steps / sm.wall_s;
        println!(
            "| 1 leader + 5 followers, B = {arenas} | {:.1} | {:.1} | {:.2} | {:.0} (wall incl. start-up: {:.0}) | {:.2e} of the ideal model, {:.2} of the in-process rapier world |",
            sm.tick_latency_us.p50,
            sm.tick_latency_us.p99,
            sm.tick_latency_us.p50 / raw.p50,
            per_s,
            rate_wall,
            per_s / inproc,
            per_s / inproc_world
        );
        rows.push(format!("{arenas},{},{},{},{},{},{}", raw.p50, raw.p99, sm.tick_latency_us.p50, sm.tick_latency_us.p99, per_s, inproc));
    }
    eprintln!("csv: arenas,raw_p50_us,raw_p99_us,tick_p50_us,tick_p99_us,robot_steps_per_s,inprocess_robot_steps_per_s");
    for r in rows {
        eprintln!("csv: {r}");
    }
    Ok(())
}

/// The default protocol through the processes beside the in-process driver, B = 1, 4 (the
/// default) and 32.
pub fn train(episodes: usize) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    println!("| arenas B | in process (s) | through processes (s) | ratio | transitions/s through processes | same weights |");
    println!("|---|---|---|---|---|---|");
    let mut csv = vec![];
    for arenas in [1usize, 4, 32] {
        let mut s = crate::scenario::Scenario { name: format!("bench-train-b{arenas}"), ..Default::default() };
        s.train.episodes = episodes;
        s.train.arenas = arenas;
        s.run.arenas = arenas;
        s.run.training = true;
        s.run.engine = crate::scenario::Engine::Ideal;
        s.run.tick_deadline_ms = 600_000;
        s.run.trace_every = 100;
        s.run.record = false;
        let t0 = Instant::now();
        let inproc = agents::train::train_in_process(&s.herding, &s.train, s.seed, arenas, |_| {});
        let inproc_s = t0.elapsed().as_secs_f64();
        let (sm, through) = supervised(&exe, s, &format!("train-{arenas}"), |sm| {
            let q = sm.qnet.as_ref().ok_or("no Q-network written")?;
            agents::qnet::QModel::load(q).map_err(|e| e.to_string())
        })?;
        let same = through == inproc.model();
        let rate = sm.transitions_received as f64 / sm.wall_s;
        println!(
            "| {arenas} | {inproc_s:.2} | {:.2} | {:.2} | {rate:.0} | {} |",
            sm.wall_s,
            sm.wall_s / inproc_s,
            if same { "yes, bit for bit" } else { "NO" }
        );
        csv.push(format!("{arenas},{episodes},{inproc_s},{},{rate},{same}", sm.wall_s));
    }
    eprintln!("csv: arenas,episodes,in_process_s,processes_s,transitions_per_s,same_weights");
    for c in csv {
        eprintln!("csv: {c}");
    }
    Ok(())
}

/// One supervised run of `s` in a temporary folder (removed afterwards, even on failure);
/// its summary and what `inspect` read from the folder before it went.
fn supervised<T>(
    exe: &std::path::Path,
    s: crate::scenario::Scenario,
    tag: &str,
    inspect: impl FnOnce(&crate::supervisor::Summary) -> Result<T, String>,
) -> Result<(crate::supervisor::Summary, T), String> {
    let out = std::env::temp_dir().join(format!("swarm-bench-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let launch = crate::supervisor::Launch {
        scenario: s,
        out: Some(out.clone()),
        exe: exe.to_path_buf(),
        startup_timeout: std::time::Duration::from_secs(60),
        resume: None,
        on_progress: None,
        record: Default::default(),
    };
    let result = crate::supervisor::run(launch).map_err(|e| e.to_string()).and_then(|sm| Ok((inspect(&sm)?, sm)));
    let _ = std::fs::remove_dir_all(&out);
    result.map(|(t, sm)| (sm, t))
}

/// A recorded (or not) run of `s`: its summary and the recording's size in bytes.
fn recorded(
    exe: &std::path::Path,
    mut s: crate::scenario::Scenario,
    record: bool,
    tag: &str,
) -> Result<(crate::supervisor::Summary, u64), String> {
    s.run.record = record;
    supervised(exe, s, tag, |sm| {
        if record && sm.recording.is_none() {
            return Err(format!("the run was not recorded: {}", sm.recording_note));
        }
        Ok(sm.recording.as_ref().and_then(|r| std::fs::metadata(r).ok()).map(|m| m.len()).unwrap_or(0))
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// The recorder's cost, recorder off and on in the same session, runs interleaved: the tick
/// latency of an evaluation run (the paper's arena, greedy on a Q-network so that every tick
/// draws eight valued arrows) and the throughput of a training run through the processes.
pub fn record(ticks: usize, episodes: usize, repeats: usize) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the swarm binary: {e}"))?;
    let recorder = exe.with_file_name("swarm-recorder");
    if !recorder.is_file() {
        return Err(format!("no recorder at {}: build it first (cargo build --release --workspace)", recorder.display()));
    }
    let repeats = repeats.max(1);
    // an untrained network of the paper's shape: its values are as good as any for drawing
    let qfile = std::env::temp_dir().join(format!("swarm-bench-record-{}-q.json", std::process::id()));
    let p = HerdingParams::default();
    let model = agents::qnet::QModel {
        net: agents::qnet::QFunction::Paper(QNet::random(p.input_len(), 10, &mut Rng::new(3))),
        followers: p.followers,
        leaders: p.leaders,
        sort_followers: false,
    };
    model.save(&qfile).map_err(|e| e.to_string())?;
    let mut eval = crate::scenario::Scenario { name: "bench-record".into(), ..Default::default() };
    eval.run.policy = agents::policy::PolicySpec::QFile(qfile.clone());
    eval.run.episodes = ticks.div_ceil(eval.herding.horizon).max(1);
    println!("recorder overhead: {repeats} x (off, on), interleaved; {} ticks per run", eval.run.episodes * eval.herding.horizon);
    println!();
    println!("| run | recorder | tick p50 (us) | tick p99 (us) | whole tick p50 (us) | recording (MiB) | recorder CPU (ms) | frames skipped | states lost | metrics lost |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (mut off50, mut on50, mut offtot, mut ontot) = (vec![], vec![], vec![], vec![]);
    for r in 0..repeats {
        for record in [false, true] {
            let (sm, bytes) = recorded(&exe, eval.clone(), record, &format!("eval-{r}-{record}"))?;
            let (p50, p99, tot) = (sm.tick_latency_us.p50, sm.tick_latency_us.p99, sm.tick_total_us.p50);
            let rec = sm.recorder.clone().unwrap_or_default();
            let f = |k: &str| rec.get(k).map(|v| v.to_string()).unwrap_or_else(|| "-".into());
            println!(
                "| {r} | {} | {p50:.1} | {p99:.1} | {tot:.1} | {:.2} | {} | {} | {} | {} |",
                if record { "on" } else { "off" },
                bytes as f64 / (1 << 20) as f64,
                f("cpu_ms"),
                f("frames_skipped"),
                f("states_lost"),
                f("metrics_lost")
            );
            if record {
                on50.push(p50);
                ontot.push(tot);
            } else {
                off50.push(p50);
                offtot.push(tot);
            }
        }
    }
    let _ = std::fs::remove_file(&qfile);
    let (a, b) = (median(&mut off50), median(&mut on50));
    let (c, d) = (median(&mut offtot), median(&mut ontot));
    println!();
    println!("tick p50, median of runs: off {a:.1} us, on {b:.1} us: on/off = {:.3} (target <= 1.10)", b / a);
    println!("whole tick p50, median of runs: off {c:.1} us, on {d:.1} us: on/off = {:.3}", d / c);
    // training throughput: the paper's protocol through the processes, B = 1
    let mut train = crate::scenario::Scenario { name: "bench-record-train".into(), ..Default::default() };
    train.train.episodes = episodes;
    train.run.training = true;
    train.run.engine = crate::scenario::Engine::Ideal;
    train.run.tick_deadline_ms = 600_000;
    train.run.trace_every = 100;
    train.run.record_every = 100;
    println!();
    println!("training {episodes} episodes through the processes (B = 1, ideal engine), recorder off and on:");
    println!();
    println!("| run | recorder | wall (s) | transitions/s | recording (MiB) | learner rows | metrics lost |");
    println!("|---|---|---|---|---|---|---|");
    let (mut off_rate, mut on_rate) = (vec![], vec![]);
    for r in 0..repeats {
        for record in [false, true] {
            let (sm, bytes) = recorded(&exe, train.clone(), record, &format!("train-{r}-{record}"))?;
            let rate = sm.transitions_received as f64 / sm.wall_s;
            let rec = sm.recorder.clone().unwrap_or_default();
            let f = |k: &str| rec.get(k).map(|v| v.to_string()).unwrap_or_else(|| "-".into());
            println!(
                "| {r} | {} | {:.2} | {rate:.0} | {:.2} | {} | {} |",
                if record { "on" } else { "off" },
                sm.wall_s,
                bytes as f64 / (1 << 20) as f64,
                f("learner_updates"),
                f("metrics_lost")
            );
            if record {
                on_rate.push(rate)
            } else {
                off_rate.push(rate)
            }
        }
    }
    let (a, b) = (median(&mut off_rate), median(&mut on_rate));
    println!();
    println!("training throughput, median of runs: off {a:.0}, on {b:.0} transitions/s: on/off = {:.3}", b / a);
    Ok(())
}
