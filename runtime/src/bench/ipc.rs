//! The multi-process tick against the raw iceoryx2 round trip between two processes.

use super::supervised;
use crate::child::{ChildArgs, ChildRole};
use crate::rundir::{Percentiles, Summary};
use agents::model::{self, ArenaState, HerdingParams, Rng};
use anyhow::anyhow;
use std::hint::black_box;
use std::time::Instant;

/// The echo side of the raw round trip: answers every state with a command, no work done.
pub fn echo(ns: &crate::transport::Namespace, names: &crate::transport::ServiceNames) -> anyhow::Result<()> {
    use crate::msg::{Command, FLAG_STOP, HELLO_TICK};
    let node = ns.node("echo")?;
    let ports = crate::transport::robot_ports(&node, names, 0, 1, std::time::Duration::from_secs(10))?;
    let send = |c: Command| -> anyhow::Result<()> { ports.send(&c).map_err(anyhow::Error::from) };
    send(Command::new(0, HELLO_TICK, 0))?;
    loop {
        ports.state_ev.timed_wait(|_| {}, std::time::Duration::from_millis(200)).map_err(|e| anyhow!("{e:?}"))?;
        if crate::transport::terminated(&node) {
            return Ok(());
        }
        while let Some(s) = ports.state.receive().map_err(|e| anyhow!("{e:?}"))? {
            let h = *s.user_header();
            if h.flags & FLAG_STOP != 0 {
                return Ok(());
            }
            send(Command::new(0, h.tick, 1))?;
        }
    }
}

fn raw_round_trip(exe: &std::path::Path, rounds: usize) -> anyhow::Result<Percentiles> {
    use crate::msg::{Pose, StateHeader, FLAG_STOP, HELLO_TICK, MSG_VERSION};
    use crate::transport::{Capacity, Namespace, ServiceNames};
    use std::time::Duration;
    let tag = Namespace::fresh_tag();
    let ns = Namespace::new(&tag)?;
    let names = ServiceNames::new(format!("swarm/bench-{tag}"));
    let node = ns.node("ping")?;
    let ports = crate::transport::world_ports(&node, &names, Capacity { robots: 1, poses: 6, arenas: 1, leaders: 1 })?;
    let mut child = ChildArgs::new(".", tag.clone(), names.prefix.clone())
        .command(exe, ChildRole::Echo)
        .spawn()
        .map_err(|e| anyhow!("cannot start the echo process: {e}"))?;
    let wait_for = |tick: u64| -> anyhow::Result<()> {
        loop {
            ports.cmd_ev.timed_wait(|_| {}, Duration::from_secs(5)).map_err(|e| anyhow!("{e:?}"))?;
            while let Some(c) = ports.cmd[0].receive().map_err(|e| anyhow!("{e:?}"))? {
                if c.user_header().tick == tick {
                    return Ok(());
                }
            }
        }
    };
    wait_for(HELLO_TICK)?;
    let publish = |tick: u64, flags: u32| -> anyhow::Result<()> {
        let mut s = ports.state.loan_slice_uninit(6).map_err(|e| anyhow!("{e:?}"))?;
        *s.user_header_mut() = StateHeader { version: MSG_VERSION, flags, tick, arenas: 1, leaders: 1, followers: 5, ..Default::default() };
        s.write_from_fn(|i| Pose { x: i as f64, y: 0.0 }).send().map_err(|e| anyhow!("{e:?}"))?;
        ports.state_ev.notify().map_err(|e| anyhow!("{e:?}"))?;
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
    Ok(Percentiles::of(&mut samples))
}

fn runtime_tick(exe: &std::path::Path, arenas: usize, ticks: usize) -> anyhow::Result<Summary> {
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
pub fn ipc(ticks: usize) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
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
    let mut bar = crate::progress::Progress::new(3, "configurations");
    for (done, arenas) in [1usize, 4, 32].into_iter().enumerate() {
        bar.update(done as u64, &format!("B = {arenas}"));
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
        bar.update(done as u64 + 1, "");
    }
    eprintln!("csv: arenas,raw_p50_us,raw_p99_us,tick_p50_us,tick_p99_us,robot_steps_per_s,inprocess_robot_steps_per_s");
    for r in rows {
        eprintln!("csv: {r}");
    }
    Ok(())
}
