//! A robot process: one leader or one follower, serving that robot in every batched arena.
//! It blocks on the world's state event, reads each state in place, and answers with one
//! command for the tick. A leader runs its policy (or, in a training run, the spec's
//! exploration around greedy on the learner's newest weights, streaming its transitions to the
//! learner); a follower runs the repulsion of eq. 7 from the leaders it sees.

use crate::ipc::{self, IpcError, LeaderLearningPorts, Namespace, ServiceNames};
use crate::msg::{
    Command, StateHeader, TransitionHeader, TransitionRecord, FLAG_EPISODE_END, FLAG_STOP, HELLO_TICK, MAX_INPUT, MSG_VERSION,
};
use crate::scenario::{Fault, FaultKind, Scenario, Visibility};
use agents::model::{self, ArenaState};
use agents::policy::{Explorer, Policy};
use agents::qnet::{Layout, QFunction};
use agents::rng::{Rng, Stream};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// What a robot did, written to `robot<id>-stats.json` at exit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotStats {
    /// Ticks answered.
    pub ticks: u64,
    /// States with another layout or version, ignored.
    pub bad_states: u64,
    /// Transitions sent to the learner (training leaders), each counted once.
    pub transitions_sent: u64,
    /// Transitions sent again to a restarted learner.
    pub transitions_resent: u64,
    /// Resident set size when the world said stop, KiB.
    pub rss_kib: Option<f64>,
    /// Proportional set size when the world said stop, KiB.
    pub pss_kib: Option<f64>,
}

/// The role of robot `id` under `scenario`: leader when `id < leaders`.
pub fn is_leader(scenario: &Scenario, id: usize) -> bool {
    id < scenario.herding.leaders
}

/// A transition whose reward is known only once the next state arrives.
#[derive(Debug, Clone)]
struct OpenTransition {
    episode: u64,
    tick: u32,
    input: Vec<f64>,
    action: u32,
    /// The state at the start of the tick (the reward needs it and the next).
    before: ArenaState,
}

/// A training leader's state: the learner's weights, and the open transition of every arena.
struct Trainee {
    ports: LeaderLearningPorts,
    net: Option<QFunction>,
    version: u64,
    explorers: Vec<Explorer>,
    /// Per arena: the transition of the current tick, closed when the next state arrives.
    open: Vec<Option<OpenTransition>>,
    buf: Vec<f64>,
    /// Every transition sent that the learner has not checkpointed yet, in order.
    unacked: Vec<TransitionRecord>,
    /// The learner incarnation the leader last heard from.
    incarnation: Option<u64>,
    /// A new learner incarnation appeared: resend `unacked`.
    resend_due: bool,
}

impl Trainee {
    /// Takes every weights sample waiting; keeps the newest.
    fn drain_weights(&mut self, layout: Layout) -> Result<(), IpcError> {
        while let Some(w) = self.ports.weights.receive().map_err(ipc::err("receiving weights"))? {
            let w = w.payload();
            if w.version != MSG_VERSION || w.layout() != Some(layout) {
                return Err(IpcError(format!(
                    "weights of layout {} {}x{}x{} (message version {}), expected {layout:?}",
                    w.network, w.inputs, w.embed, w.hidden, w.version
                )));
            }
            // forget what the learner has safely checkpointed
            let cp = w.checkpointed;
            self.unacked.retain(|r| r.episode >= cp);
            if self.incarnation.is_some_and(|i| i != w.incarnation) {
                self.resend_due = true;
            }
            self.incarnation = Some(w.incarnation);
            if self.net.is_none() || w.weights_version > self.version {
                let len = (w.len as usize).min(w.params.len());
                self.net = QFunction::from_flat(layout, &w.params[..len]);
                self.version = w.weights_version;
            }
        }
        Ok(())
    }

    /// Blocks until weights of at least `version` arrived (the learner fitted every earlier round).
    fn wait_for(
        &mut self,
        node: &iceoryx2::prelude::Node<ipc::Svc>,
        id: usize,
        version: u64,
        layout: Layout,
        stats: &mut RobotStats,
    ) -> Result<bool, IpcError> {
        let start = Instant::now();
        loop {
            self.drain_weights(layout)?;
            self.resend(id, stats)?;
            if self.net.is_some() && self.version >= version {
                return Ok(true);
            }
            if ipc::terminated(node) {
                return Ok(false);
            }
            if start.elapsed() > Duration::from_secs(600) {
                return Err(IpcError(format!("no weights of version {version} from the learner within 600 s (have {})", self.version)));
            }
            self.ports.weights_ev.timed_wait(|_| {}, Duration::from_millis(200)).map_err(ipc::err("waiting for weights"))?;
        }
    }
}

/// Returns the heap's free memory to the system (glibc's `malloc_trim`).
fn trim_heap() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only releases free heap pages; it touches no live allocation.
    unsafe {
        libc::malloc_trim(0);
    }
}

/// Runs robot `id` until the world says stop, the process is terminated, or its supervisor dies.
///
/// `incarnation` counts restarts: injected faults hit the first incarnation only.
pub fn run(
    scenario: &Scenario,
    ns: &Namespace,
    names: &ServiceNames,
    id: usize,
    incarnation: u32,
    stats: &mut RobotStats,
) -> Result<(), IpcError> {
    let p = &scenario.herding;
    let robots = p.leaders + p.followers;
    if id >= robots {
        return Err(IpcError(format!("robot id {id} is unknown: the scenario has {robots} robots (ids 0..{robots})")));
    }
    let leader = is_leader(scenario, id);
    let training = leader && scenario.run.training;
    let mut policy: Option<Box<dyn Policy + Send>> =
        if leader && !training { Some(scenario.run.policy.build(p).map_err(IpcError)?) } else { None };
    let node = ns.node(&format!("robot{id}"))?;
    let ports = ipc::robot_ports(&node, names, id, scenario.run.arenas, Duration::from_secs(60))?;
    // opening the services of a big run allocates and frees a lot; give it back to the system
    // (a thousand robot processes each keeping megabytes of freed heap is gigabytes)
    trim_heap();
    let arenas = scenario.run.arenas;
    let mut trainee = if training {
        Some(Trainee {
            ports: ipc::leader_learning_ports(&node, names, arenas, Duration::from_secs(60))?,
            net: None,
            version: 0,
            explorers: vec![],
            open: vec![None; arenas],
            buf: vec![],
            unacked: vec![],
            incarnation: None,
            resend_due: false,
        })
    } else {
        None
    };
    let layout = Layout::of(p, &scenario.train);
    let total_episodes = scenario.train.episodes as u64;
    let faults: Vec<Fault> =
        if incarnation == 0 { scenario.faults.iter().filter(|f| f.robot() == Some(id)).cloned().collect() } else { vec![] };
    let delta_view = leader && scenario.run.visibility == Visibility::Delta;
    let mut seen = ArenaState { leaders: vec![], followers: vec![] };
    let parent = std::os::unix::process::parent_id();
    let mut last_tick: Option<u64> = None;
    let mut rngs: Vec<Rng> = vec![];
    let mut state = ArenaState { leaders: vec![], followers: vec![] };
    let mut records: Vec<TransitionRecord> = vec![];
    let mut cmd = Command::new(id as u32, 0, arenas as u32);
    loop {
        if last_tick.is_none() {
            // greet until the first state arrives; the world counts each robot once
            ports.send(&Command::new(id as u32, HELLO_TICK, 0))?;
        }
        let woken = ports.state_ev.timed_wait(|_| {}, Duration::from_millis(200)).map_err(ipc::err("waiting for the state"))?;
        // a robot told to stop (SIGTERM) or whose supervisor died stops. The termination flag
        // is an atomic load; the parent is a system call (a thousand robots asking cost about a
        // microsecond each per tick), asked only when no state came. A signal that arrives while
        // the robot sleeps ends its wait at once.
        if ipc::terminated(&node) || (woken == 0 && std::os::unix::process::parent_id() != parent) {
            return Ok(());
        }
        // every state in order: an episode's end must not be skipped
        while let Some(sample) = ports.state.receive().map_err(ipc::err("receiving the state"))? {
            let h: StateHeader = *sample.user_header();
            if h.version != MSG_VERSION {
                stats.bad_states += 1;
                continue;
            }
            if h.flags & FLAG_STOP != 0 {
                if let Some((rss, pss)) = crate::supervisor::memory_kib(std::process::id()) {
                    stats.rss_kib = Some(rss);
                    stats.pss_kib = Some(pss);
                }
                return Ok(());
            }
            let end = h.flags & FLAG_EPISODE_END != 0;
            if !end && last_tick.is_some_and(|t| h.tick <= t) {
                continue;
            }
            let (n_arenas, nl, nf) = (h.arenas as usize, h.leaders as usize, h.followers as usize);
            let per = nl + nf;
            let poses = sample.payload();
            if nl != p.leaders || nf != p.followers || n_arenas != arenas || poses.len() < arenas * per {
                stats.bad_states += 1;
                continue;
            }
            if !end && (h.episode_tick == 0 || rngs.len() != arenas) {
                // a new episode, or a restarted robot joining one mid-way
                rngs = (0..arenas)
                    .map(|a| Rng::derive(Stream::Policy, scenario.seed, h.round * arenas as u64 + a as u64, id as u64))
                    .collect();
                if let Some(tr) = trainee.as_mut() {
                    // round r acts on the weights fitted after every episode of rounds < r
                    let need = (h.round * arenas as u64).min(total_episodes);
                    if !tr.wait_for(&node, id, need, layout, stats)? {
                        return Ok(());
                    }
                    tr.explorers = (0..arenas)
                        .map(|a| Explorer::new(&scenario.train, scenario.seed, h.round * arenas as u64 + a as u64, id))
                        .collect();
                }
            }
            cmd.restart(id as u32, h.tick, arenas as u32);
            records.clear();
            for a in 0..arenas {
                let arena = &poses[a * per..(a + 1) * per];
                state.leaders.clear();
                state.leaders.extend(arena[..nl].iter().map(|q| [q.x, q.y]));
                if !leader {
                    // a follower needs the leaders and itself only (eq. 7): O(L), not O(L + F),
                    // per follower and tick (a thousand followers copying the whole state
                    // every tick is a million poses)
                    if !end {
                        let me = arena[id];
                        cmd.velocity[a] = model::follower_velocity([me.x, me.y], &state.leaders, p);
                    }
                    continue;
                }
                state.followers.clear();
                state.followers.extend(arena[nl..].iter().map(|q| [q.x, q.y]));
                if let Some(tr) = trainee.as_mut() {
                    if let Some(OpenTransition { episode, tick, input, action, before }) = tr.open[a].take() {
                        let mut r = TransitionRecord {
                            episode,
                            arena: a as u32,
                            tick,
                            action,
                            input_len: input.len() as u32,
                            reward: agents::train::reward(&before, &state, p, &scenario.train),
                            ..Default::default()
                        };
                        r.input[..input.len().min(MAX_INPUT)].copy_from_slice(&input[..input.len().min(MAX_INPUT)]);
                        if episode < total_episodes {
                            records.push(r);
                        }
                    }
                    if end {
                        continue;
                    }
                    let net = tr.net.as_ref().ok_or_else(|| IpcError("no weights yet".into()))?;
                    let k = agents::train::training_heading(
                        &mut tr.explorers[a],
                        net,
                        &state,
                        id,
                        p,
                        scenario.train.sort_followers,
                        &mut tr.buf,
                    );
                    let input = agents::train::q_input(&state, scenario.train.sort_followers, p);
                    tr.open[a] = Some(OpenTransition {
                        episode: h.round * arenas as u64 + a as u64,
                        tick: h.episode_tick,
                        input,
                        action: k as u32,
                        before: state.clone(),
                    });
                    cmd.heading[a] = k as i32;
                    cmd.velocity[a] = model::leader_velocity(k, p);
                } else if end {
                    continue;
                } else if let Some(pol) = policy.as_mut() {
                    let view = if delta_view {
                        // only the followers within delta of this leader; with none in sight
                        // the leader heads for the arena's centre to find the flock
                        let me = state.leaders[id];
                        seen.leaders.clone_from(&state.leaders);
                        seen.followers.clear();
                        seen.followers
                            .extend(state.followers.iter().filter(|f| ((f[0] - me[0]).powi(2) + (f[1] - me[1]).powi(2)).sqrt() <= p.delta));
                        if seen.followers.is_empty() {
                            seen.followers.push([p.width / 2.0, p.height / 2.0]);
                        }
                        &seen
                    } else {
                        &state
                    };
                    let k = pol.heading(view, id, &mut rngs[a]);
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
            for f in &faults {
                let active = h.tick >= f.at && h.tick < f.at + f.ticks.max(1);
                match f.kind {
                    FaultKind::Kill if h.tick == f.at && !end => {
                        eprintln!("robot {id}: injected fault: killing myself at tick {}", h.tick);
                        // SAFETY: kill(2) on this very process; it does not return.
                        unsafe { libc::kill(std::process::id() as i32, libc::SIGKILL) };
                    }
                    FaultKind::Stall if h.tick == f.at && !end => {
                        eprintln!("robot {id}: injected fault: stalling {} ms at tick {}", f.duration_ms, h.tick);
                        std::thread::sleep(Duration::from_millis(f.duration_ms));
                    }
                    FaultKind::Nan if active => cmd.velocity.iter_mut().for_each(|v| *v = [f64::NAN, f64::NAN]),
                    FaultKind::Huge if active => cmd.velocity.iter_mut().for_each(|v| *v = [1e6, -1e6]),
                    _ => {}
                }
            }
            if let Some(tr) = trainee.as_mut() {
                // notice a restarted learner within a tick, not only at the next round
                tr.drain_weights(layout)?;
                tr.resend(id, stats)?;
                if !records.is_empty() {
                    send_transitions(tr, id, h.tick, &records, false)?;
                    stats.transitions_sent += records.len() as u64;
                    tr.unacked.extend_from_slice(&records);
                }
            }
            if !end {
                ports.send(&cmd)?;
                last_tick = Some(h.tick);
                stats.ticks += 1;
            }
        }
    }
}

impl Trainee {
    /// Resends every unacknowledged transition to a restarted learner, in chunks.
    fn resend(&mut self, id: usize, stats: &mut RobotStats) -> Result<(), IpcError> {
        if !self.resend_due {
            return Ok(());
        }
        self.resend_due = false;
        eprintln!("robot {id}: the learner restarted; resending {} transitions it had not checkpointed", self.unacked.len());
        // in samples no longer than the publisher was made for: one record per arena
        for chunk in self.unacked.chunks(self.open.len().max(1)) {
            send_transitions(self, id, 0, chunk, true)?;
            stats.transitions_resent += chunk.len() as u64;
        }
        Ok(())
    }
}

fn send_transitions(tr: &Trainee, id: usize, tick: u64, records: &[TransitionRecord], resend: bool) -> Result<(), IpcError> {
    let mut sample = tr.ports.transitions.loan_slice_uninit(records.len()).map_err(ipc::err("loaning a transitions sample"))?;
    *sample.user_header_mut() = TransitionHeader { version: MSG_VERSION, leader: id as u32, tick, resend: u32::from(resend), reserved: 0 };
    let sample = sample.write_from_fn(|i| records[i]);
    sample.send().map_err(ipc::err("sending transitions"))?;
    tr.ports.transitions_ev.notify().map_err(ipc::err("notifying the learner"))?;
    Ok(())
}
