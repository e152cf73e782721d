//! A robot process: one leader or one follower, serving that robot in every batched arena.
//! It blocks on the world's state event, reads each state in place, and answers with one
//! command for the tick. A leader runs its policy (on its [`view`] when the scenario says
//! `visibility = "delta"`) or, in a training run, the model's exploration (docs/model.md)
//! around greedy on the learner's newest weights, streaming its transitions to the learner
//! ([`trainee`]); a follower runs the repulsion of eq. 7 from the leaders. [`role`] decides
//! which robot is what.

pub mod role;
pub mod trainee;
pub mod view;

pub use role::{role_name, Role};

use crate::msg::{Command, Pose, StateHeader, TransitionRecord, FLAG_EPISODE_END, FLAG_STOP, HELLO_TICK, MAX_INPUT, MSG_VERSION};
use crate::rundir::RobotStats;
use crate::scenario::{Fault, Scenario, Visibility};
use crate::transport::{self as ipc, IpcError, Namespace, RobotPorts, ServiceNames};
use agents::learn::Explorer;
use agents::model::{self, ArenaState, Rng, Stream};
use agents::nets::Layout;
use agents::policy::Policy;
use role::{fault_action, faults_of, FaultAction};
use std::time::Duration;
use trainee::{OpenTransition, Trainee};

/// Why a robot stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// The supervisor asked for a robot the scenario does not have.
    #[error("robot id {id} is unknown: the scenario has {robots} robots (ids 0..{robots})")]
    UnknownRobot {
        /// The id asked for.
        id: usize,
        /// Robots of the scenario.
        robots: usize,
    },
    /// The leader's policy cannot be built (a missing or refused Q-file).
    #[error("policy: {0}")]
    Policy(String),
    /// The learner's weights did not come, or are not for this scenario.
    #[error("{0}")]
    Weights(String),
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
) -> Result<(), RobotError> {
    let p = &scenario.herding;
    let robots = p.leaders + p.followers;
    let role = Role::of(scenario, id).ok_or(RobotError::UnknownRobot { id, robots })?;
    let policy = if role == Role::Leader { Some(scenario.leader_policy().map_err(RobotError::Policy)?) } else { None };
    let node = ns.node(&format!("robot{id}"))?;
    let ports = ipc::robot_ports(&node, names, id, scenario.run.arenas, Duration::from_secs(60))?;
    // opening the services of a big run allocates and frees a lot; give it back to the system
    // (a thousand robot processes each keeping megabytes of freed heap is gigabytes)
    crate::os::trim_heap();
    let arenas = scenario.run.arenas;
    let trainee = match role {
        Role::Trainee => Some(Trainee::new(ipc::leader_learning_ports(&node, names, arenas, Duration::from_secs(60))?, arenas)),
        _ => None,
    };
    let mut robot = Robot {
        scenario,
        id,
        role,
        policy,
        trainee,
        faults: faults_of(scenario, id, incarnation),
        layout: Layout::of(p, &scenario.train),
        delta_view: scenario.run.visibility == Visibility::Delta,
        last_tick: None,
        rngs: vec![],
        worlds: vec![],
        state: ArenaState { leaders: vec![], followers: vec![] },
        records: vec![],
        cmd: Command::new(id as u32, 0, arenas as u32),
    };
    let parent = std::os::unix::process::parent_id();
    loop {
        if robot.last_tick.is_none() {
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
            if !robot.on_state(&node, &ports, sample, stats)? {
                return Ok(());
            }
        }
    }
}

/// A robot process between two states.
struct Robot<'a> {
    scenario: &'a Scenario,
    id: usize,
    role: Role,
    policy: Option<Box<dyn Policy + Send>>,
    trainee: Option<Trainee>,
    faults: Vec<Fault>,
    layout: Layout,
    /// Leaders decide from their own view only (`visibility = "delta"`).
    delta_view: bool,
    last_tick: Option<u64>,
    /// Each arena's world this episode (`Scenario::episode_world`: its own anchor when the
    /// scenario draws one per episode).
    worlds: Vec<agents::model::HerdingParams>,
    /// One random stream per arena, for the episode at hand.
    rngs: Vec<Rng>,
    /// The arena at hand (a follower fills in the leaders only).
    state: ArenaState,
    /// The transitions closed by this state, one per arena.
    records: Vec<TransitionRecord>,
    cmd: Command,
}

impl Robot<'_> {
    /// Answers one state; false when the robot is to stop (the world's stop, or a stop asked
    /// while it waited for weights).
    fn on_state(
        &mut self,
        node: &iceoryx2::prelude::Node<ipc::Svc>,
        ports: &RobotPorts,
        sample: iceoryx2::sample::Sample<ipc::Svc, [Pose], StateHeader>,
        stats: &mut RobotStats,
    ) -> Result<bool, RobotError> {
        let (p, id, arenas) = (&self.scenario.herding, self.id, self.scenario.run.arenas);
        let h: StateHeader = *sample.user_header();
        if h.version != MSG_VERSION {
            stats.bad_states += 1;
            return Ok(true);
        }
        if h.flags & FLAG_STOP != 0 {
            if let Some((rss, pss)) = crate::os::memory_kib(std::process::id()) {
                stats.rss_kib = Some(rss);
                stats.pss_kib = Some(pss);
            }
            return Ok(false);
        }
        let end = h.flags & FLAG_EPISODE_END != 0;
        if !end && self.last_tick.is_some_and(|t| h.tick <= t) {
            return Ok(true);
        }
        let (n_arenas, nl, nf) = (h.arenas as usize, h.leaders as usize, h.followers as usize);
        let per = nl + nf;
        let poses = sample.payload();
        if nl != p.leaders || nf != p.followers || n_arenas != arenas || poses.len() < arenas * per {
            stats.bad_states += 1;
            return Ok(true);
        }
        if !end && (h.episode_tick == 0 || self.rngs.len() != arenas) && !self.start_episode(node, &h, stats)? {
            return Ok(false);
        }
        self.cmd.restart(id as u32, h.tick, arenas as u32);
        self.records.clear();
        for a in 0..arenas {
            self.act(a, &h, end, &poses[a * per..(a + 1) * per])?;
        }
        drop(sample);
        self.inject_faults(h.tick, end);
        if let Some(tr) = self.trainee.as_mut() {
            // notice a restarted learner within a tick, not only at the next round
            tr.drain_weights(self.layout)?;
            tr.resend(id, stats)?;
            if !self.records.is_empty() {
                tr.stream(id, h.tick, &self.records, stats)?;
            }
        }
        if !end {
            ports.send(&self.cmd)?;
            self.last_tick = Some(h.tick);
            stats.ticks += 1;
        }
        Ok(true)
    }

    /// A new episode, or a restarted robot joining one mid-way: fresh random streams; a
    /// trainee waits for the weights its round acts on. False when asked to stop meanwhile.
    fn start_episode(
        &mut self,
        node: &iceoryx2::prelude::Node<ipc::Svc>,
        h: &StateHeader,
        stats: &mut RobotStats,
    ) -> Result<bool, RobotError> {
        let (s, id, arenas) = (self.scenario, self.id, self.scenario.run.arenas as u64);
        self.rngs = (0..arenas).map(|a| Rng::derive(Stream::Policy, s.seed, h.round * arenas + a, id as u64)).collect();
        self.worlds = (0..arenas as usize).map(|a| s.episode_world(h.round, a).into_owned()).collect();
        if let Some(tr) = self.trainee.as_mut() {
            // round r acts on the weights fitted after every episode of rounds < r
            let need = (h.round * arenas).min(s.train.episodes as u64);
            if !tr.wait_for(node, id, need, self.layout, stats)? {
                return Ok(false);
            }
            tr.explorers = (0..arenas).map(|a| Explorer::new(&s.train, s.seed, h.round * arenas + a, id)).collect();
        }
        Ok(true)
    }

    /// This robot's command in arena `a` (its poses `arena`, leaders first) of state `h`.
    fn act(&mut self, a: usize, h: &StateHeader, end: bool, arena: &[Pose]) -> Result<(), RobotError> {
        // (a robot that joins on an episode's end state has no episode yet: the scenario's world)
        let (p, id, nl) = (self.worlds.get(a).unwrap_or(&self.scenario.herding), self.id, h.leaders as usize);
        self.state.leaders.clear();
        self.state.leaders.extend(arena[..nl].iter().map(|q| [q.x, q.y]));
        if self.role == Role::Follower {
            // a follower needs the leaders and itself only (eq. 7): O(L), not O(L + F), per
            // follower and tick (a thousand followers copying the whole state every tick is a
            // million poses)
            if !end {
                let me = arena[id];
                self.cmd.velocity[a] = model::follower_velocity([me.x, me.y], &self.state.leaders, p);
            }
            return Ok(());
        }
        self.state.followers.clear();
        self.state.followers.extend(arena[nl..].iter().map(|q| [q.x, q.y]));
        if self.trainee.is_some() {
            return self.train(a, h, end);
        }
        if end {
            return Ok(());
        }
        if let Some(pol) = self.policy.as_mut() {
            // with delta visibility the policy builds this leader's view first and sees nothing
            // else (`Scenario::leader_policy`)
            pol.set_anchor(p.anchor);
            let k = pol.heading(&self.state, id, &mut self.rngs[a]);
            self.cmd.heading[a] = k as i32;
            self.cmd.velocity[a] = model::leader_velocity(k, p);
            if let Some(v) = pol.last_values() {
                self.cmd.values[a] = v.map(|x| x as f32);
            }
        }
        Ok(())
    }

    /// A trainee in arena `a`: closes the transition the last state opened (its reward needs
    /// this state), then, unless the episode ended, explores and opens the next.
    fn train(&mut self, a: usize, h: &StateHeader, end: bool) -> Result<(), RobotError> {
        let (s, id) = (self.scenario, self.id);
        let (p, total_episodes, arenas) = (self.worlds.get(a).unwrap_or(&s.herding), s.train.episodes as u64, s.run.arenas as u64);
        let Some(tr) = self.trainee.as_mut() else { return Ok(()) };
        if let Some(OpenTransition { episode, tick, input, action, before }) = tr.open[a].take() {
            let mut r = TransitionRecord {
                episode,
                arena: a as u32,
                tick,
                action,
                input_len: input.len() as u32,
                reward: agents::learn::reward(&before, &self.state, p, &s.train),
                ..Default::default()
            };
            r.input[..input.len().min(MAX_INPUT)].copy_from_slice(&input[..input.len().min(MAX_INPUT)]);
            if episode < total_episodes {
                self.records.push(r);
            }
        }
        if end {
            return Ok(());
        }
        let net = tr.net.as_ref().ok_or_else(|| RobotError::Weights("no weights yet".into()))?;
        let k = if self.delta_view {
            // the leader's own view, as a state of its own (the leader first): the team network
            // gives it the values it gives the whole state for this leader, bit for bit
            let seen = agents::model::leader_view(&self.state, id, p).to_state();
            agents::learn::training_heading(&mut tr.explorers[a], net, &seen, 0, p, &s.train, &mut tr.buf)
        } else {
            agents::learn::training_heading(&mut tr.explorers[a], net, &self.state, id, p, &s.train, &mut tr.buf)
        };
        let input = agents::learn::q_input(&self.state, s.train.sort_followers, p);
        tr.open[a] = Some(OpenTransition {
            episode: h.round * arenas + a as u64,
            tick: h.episode_tick,
            input,
            action: k as u32,
            before: self.state.clone(),
        });
        self.cmd.heading[a] = k as i32;
        self.cmd.velocity[a] = model::leader_velocity(k, p);
        Ok(())
    }

    /// The scenario's faults for this robot at `tick`.
    fn inject_faults(&mut self, tick: u64, end: bool) {
        for f in &self.faults {
            match fault_action(f, tick, end) {
                FaultAction::None => {}
                FaultAction::Kill => {
                    tracing::warn!("robot {}: injected fault: killing myself at tick {tick}", self.id);
                    crate::os::signal(std::process::id(), libc::SIGKILL);
                }
                FaultAction::Stall(ms) => {
                    tracing::warn!("robot {}: injected fault: stalling {ms} ms at tick {tick}", self.id);
                    std::thread::sleep(Duration::from_millis(ms));
                }
                FaultAction::Velocity(v) => self.cmd.velocity.iter_mut().for_each(|x| *x = v),
            }
        }
    }
}
