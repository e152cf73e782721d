//! A robot process: one leader or one follower, serving that robot in every batched arena.
//! It blocks on the world's state event, reads the state in place, and answers with one
//! command for the tick. A leader runs its policy; a follower the repulsion of eq. 7 from the
//! leaders it sees.

use crate::ipc::{self, IpcError, Namespace, ServiceNames};
use crate::msg::{Command, StateHeader, FLAG_STOP, HELLO_TICK, MSG_VERSION};
use crate::scenario::Scenario;
use agents::model::{self, ArenaState};
use agents::policy::Policy;
use agents::rng::{Rng, Stream};
use std::time::Duration;

/// What a robot did, for its exit report.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RobotStats {
    /// Ticks answered.
    pub ticks: u64,
    /// States with another layout version, ignored.
    pub bad_states: u64,
}

/// The role of robot `id` under `scenario`: leader when `id < leaders`.
pub fn is_leader(scenario: &Scenario, id: usize) -> bool {
    id < scenario.herding.leaders
}

/// Runs robot `id` until the world says stop, the process is terminated, or its supervisor dies.
pub fn run(scenario: &Scenario, ns: &Namespace, names: &ServiceNames, id: usize) -> Result<RobotStats, IpcError> {
    let p = &scenario.herding;
    let robots = p.leaders + p.followers;
    if id >= robots {
        return Err(IpcError(format!("robot id {id} is unknown: the scenario has {robots} robots (ids 0..{robots})")));
    }
    let leader = is_leader(scenario, id);
    let mut policy: Option<Box<dyn Policy + Send>> = if leader { Some(scenario.run.policy.build(p).map_err(IpcError)?) } else { None };
    let node = ns.node(&format!("robot{id}"))?;
    let ports = ipc::robot_ports(&node, names, Duration::from_secs(30))?;
    let parent = std::os::unix::process::parent_id();
    // greet until the world has a state out (it answers greetings by starting the first tick)
    let mut stats = RobotStats::default();
    let mut last_tick: Option<u64> = None;
    let mut rngs: Vec<Rng> = vec![];
    let mut state = ArenaState { leaders: vec![], followers: vec![] };
    loop {
        if last_tick.is_none() {
            // greet until the first state arrives; the world counts each robot once
            send(&ports, Command::new(id as u32, HELLO_TICK, 0))?;
        }
        ports.state_ev.timed_wait(|_| {}, Duration::from_millis(200)).map_err(ipc::err("waiting for the state"))?;
        if ipc::terminated(&node) || std::os::unix::process::parent_id() != parent {
            return Ok(stats);
        }
        // the newest state wins; older ones are dropped
        let mut newest = None;
        while let Some(sample) = ports.state.receive().map_err(ipc::err("receiving the state"))? {
            newest = Some(sample);
        }
        let Some(sample) = newest else { continue };
        let h: StateHeader = *sample.user_header();
        if h.version != MSG_VERSION {
            stats.bad_states += 1;
            continue;
        }
        if h.flags & FLAG_STOP != 0 {
            return Ok(stats);
        }
        if last_tick.is_some_and(|t| h.tick <= t) {
            continue;
        }
        let (arenas, nl, nf) = (h.arenas as usize, h.leaders as usize, h.followers as usize);
        let per = nl + nf;
        let poses = sample.payload();
        if nl != p.leaders || nf != p.followers || poses.len() < arenas * per || arenas > crate::msg::MAX_ARENAS {
            stats.bad_states += 1;
            continue;
        }
        if h.episode_tick == 0 || rngs.len() != arenas {
            rngs = (0..arenas).map(|a| Rng::derive(Stream::Policy, scenario.seed, h.round * arenas as u64 + a as u64, id as u64)).collect();
        }
        let mut cmd = Command::new(id as u32, h.tick, arenas as u32);
        for a in 0..arenas {
            let arena = &poses[a * per..(a + 1) * per];
            state.leaders.clear();
            state.leaders.extend(arena[..nl].iter().map(|q| [q.x, q.y]));
            state.followers.clear();
            state.followers.extend(arena[nl..].iter().map(|q| [q.x, q.y]));
            if let Some(pol) = policy.as_mut() {
                let k = pol.heading(&state, id, &mut rngs[a]);
                cmd.heading[a] = k as i32;
                cmd.velocity[a] = model::leader_velocity(k, p);
                if let Some(v) = pol.last_values() {
                    cmd.values[a] = v.map(|x| x as f32);
                }
            } else {
                cmd.velocity[a] = model::follower_velocity(state.followers[id - nl], &state.leaders, p);
            }
        }
        drop(sample);
        send(&ports, cmd)?;
        last_tick = Some(h.tick);
        stats.ticks += 1;
    }
}

fn send(ports: &ipc::RobotPorts, c: Command) -> Result<(), IpcError> {
    let sample = ports.cmd.loan_uninit().map_err(ipc::err("loaning a command"))?;
    sample.write_payload(c).send().map_err(ipc::err("sending a command"))?;
    ports.cmd_ev.notify().map_err(ipc::err("notifying the world"))?;
    Ok(())
}
