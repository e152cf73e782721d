//! The world process: owns one rapier2d arena per batched arena and the clock. Each tick it
//! publishes the state of every arena, waits for every robot's command (or the deadline),
//! applies them, steps the physics, and writes the trace.

use crate::cli::TraceLine;
use crate::ipc::{self, IpcError, Namespace, ServiceNames, WorldPorts};
use crate::msg::{
    ArenaCommand, ArenaMetrics, CommandHeader, LeaderHeading, MetricsHeader, Pose, StateHeader, FLAG_EPISODE_END, FLAG_EPISODE_START,
    FLAG_STOP, HELLO_TICK, MSG_VERSION,
};
use crate::scenario::{Engine, Mode, Scenario};
use agents::model::{self, ArenaState};
use physics::{PhysicsConfig, RapierArena};

use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

/// Latency percentiles in microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Samples.
    pub count: usize,
}

impl Percentiles {
    /// Percentiles of `samples` (sorted in place).
    pub fn of(samples: &mut [f64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        samples.sort_by(f64::total_cmp);
        let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
        Self { p50: at(0.5), p90: at(0.9), p99: at(0.99), max: at(1.0), count: samples.len() }
    }
}

/// The outcome of one arena-episode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    /// Episode index (round * arenas + arena).
    pub episode: u64,
    /// Arena.
    pub arena: usize,
    /// J(0).
    pub j0: f64,
    /// J(T).
    pub j_end: f64,
    /// chi(T).
    pub chi: f64,
    /// Every follower within r at T.
    pub success: bool,
}

/// What the world measured, written to `world-stats.json` in the run folder.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct WorldStats {
    /// Ticks stepped.
    pub ticks: u64,
    /// Episode rounds completed (each runs every arena).
    pub rounds: u64,
    /// Commands that missed their tick's deadline (robot held still).
    pub deadline_misses: u64,
    /// Commands refused: wrong version, unknown robot, stale tick, non-finite numbers.
    pub rejected_commands: u64,
    /// Publish-to-last-command latency per tick, microseconds.
    pub tick_latency_us: Percentiles,
    /// Whole tick (exchange + physics + trace), microseconds.
    pub tick_total_us: Percentiles,
    /// Every arena-episode.
    pub episodes: Vec<EpisodeMetrics>,
    /// Why the world stopped early, if it did.
    pub stopped_early: Option<String>,
    /// Commands that arrived after their tick (dropped).
    pub stale_commands: u64,
    /// Real-time ticks that took longer than their period.
    pub overruns: u64,
    /// Refusals written to the world's log (the first 1000).
    #[serde(skip)]
    pub logged: u64,
    /// Times the world woke up to collect commands, over all ticks.
    #[serde(default)]
    pub exchange_wakes: u64,
    /// Whether the world woke the robots at SCHED_FIFO ([`FanOut`]).
    #[serde(default)]
    pub fanout_fifo: bool,
    /// The CPU the world ran on when it pinned itself ([`pin_world`]).
    #[serde(default)]
    pub world_cpu: Option<usize>,
}

/// Pins the world to one CPU: `SWARM_WORLD_CPU=N` that one, `none` none, unset the first CPU
/// this process may run on (when it may run on more than one). The robots stay free. Why: a
/// robot the world wakes goes back to the CPU it last ran on unless that CPU is busy and the
/// waker runs elsewhere, and with a world that wanders across the cores the robots that last
/// ran beside it queue up behind it while the other core idles; a world that stays on one core
/// wakes half of them from the other one, where the kernel places them by load (A/B at 1000
/// robots, one binary with and without: 1.040, 1.049, 1.127, 1.032 ticks/s). Returns the CPU.
pub fn pin_world() -> Option<usize> {
    let cpus = match allowed_cpus() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("world: not pinned: sched_getaffinity failed: {e}");
            return None;
        }
    };
    let cpu = match std::env::var("SWARM_WORLD_CPU").ok().as_deref() {
        Some("none") => {
            eprintln!("world: not pinned (SWARM_WORLD_CPU=none)");
            return None;
        }
        Some(v) => match v.parse::<usize>() {
            Ok(c) if cpus.contains(&c) => c,
            _ => {
                eprintln!("world: not pinned: SWARM_WORLD_CPU={v:?} is not one of the CPUs this process may use ({cpus:?})");
                return None;
            }
        },
        None if cpus.len() < 2 => return None,
        None => cpus[0],
    };
    // SAFETY: as above: the set with the one CPU, passed with its size.
    let mut one: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `cpu` is below CPU_SETSIZE (it came from the set).
    unsafe { libc::CPU_SET(cpu, &mut one) };
    // SAFETY: sched_setaffinity(2) on this process with a valid set.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &one) } != 0 {
        eprintln!("world: not pinned to CPU {cpu}: {}", std::io::Error::last_os_error());
        return None;
    }
    eprintln!("world: pinned to CPU {cpu} of {cpus:?}");
    Some(cpu)
}

/// The CPUs this process may run on (sched_getaffinity(2)), in ascending order.
pub fn allowed_cpus() -> Result<Vec<usize>, std::io::Error> {
    // SAFETY: a zeroed cpu_set_t is the empty set; sched_getaffinity(2) fills it for this process.
    let mut allowed: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: as above, with the set's true size.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut allowed) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: CPU_ISSET reads the set for an index below CPU_SETSIZE.
    Ok((0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &allowed) }).collect())
}

/// The world's scheduling while it wakes the robots. A lock-step tick starts with the world
/// waking every robot, one `futex(WAKE)` each; at the normal priority the robots it has woken on
/// its own core preempt it, and it wakes the rest a few at a time between them while the other
/// core idles (`perf sched timehist` of a 1000-robot tick: 5 wake-ups, then 20-50 us off the
/// CPU, again and again). For the wake-up only, the world raises itself to SCHED_FIFO 1, and
/// returns to its own policy for everything else: at SCHED_FIFO throughout, every command's
/// notification would preempt a robot to wake the world (measured 0.69x the ticks/s), while
/// at its normal priority the world wakes a few times per tick to collect commands.
///
/// SCHED_FIFO needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of 1 or more; without, the world
/// stays at its normal priority (and says so in its log). `SWARM_WORLD_FIFO=0` turns it off.
/// Only when processes run changes, never what they compute: lock-step traces are the same.
pub struct FanOut {
    /// The policy to return to after the wake-up; None when not raising.
    normal: Option<libc::c_int>,
}

impl FanOut {
    /// Decides once, at the world's start, whether the wake-ups run at SCHED_FIFO; the reason
    /// goes to the world's log.
    pub fn probe() -> Self {
        let off = std::env::var("SWARM_WORLD_FIFO").is_ok_and(|v| v == "0");
        // SAFETY: sched_getscheduler(2) on this process.
        let policy = unsafe { libc::sched_getscheduler(0) };
        let normal = if off {
            eprintln!("world: the robots' wake-up runs at the normal priority (SWARM_WORLD_FIFO=0)");
            None
        } else if ![libc::SCHED_OTHER, libc::SCHED_BATCH, libc::SCHED_IDLE].contains(&policy) {
            eprintln!("world: already real-time (policy {policy}); the robots' wake-up runs as the rest");
            None
        } else if let Err(e) = set_policy(libc::SCHED_FIFO, 1) {
            eprintln!("world: the robots' wake-up runs at the normal priority (SCHED_FIFO: {e})");
            None
        } else {
            let _ = set_policy(policy, 0);
            eprintln!("world: the robots' wake-up runs at SCHED_FIFO 1");
            Some(policy)
        };
        Self { normal }
    }

    /// True when the wake-ups run at SCHED_FIFO.
    pub fn fifo(&self) -> bool {
        self.normal.is_some()
    }

    /// Runs `wake` at SCHED_FIFO (if this world may), then returns to the normal policy.
    fn run<T>(&self, wake: impl FnOnce() -> T) -> T {
        let Some(policy) = self.normal else { return wake() };
        let _ = set_policy(libc::SCHED_FIFO, 1);
        let out = wake();
        let _ = set_policy(policy, 0);
        out
    }
}

/// sched_setscheduler(2) of this process.
fn set_policy(policy: libc::c_int, priority: libc::c_int) -> Result<(), std::io::Error> {
    // SAFETY: sched_setscheduler(2) on this process with a valid sched_param.
    if unsafe { libc::sched_setscheduler(0, policy, &libc::sched_param { sched_priority: priority }) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Logs one refusal to the world's log (stderr), the first 1000 of a run.
fn log_refusal(logged: &mut u64, line: impl FnOnce() -> String) {
    *logged += 1;
    if *logged <= 1000 {
        eprintln!("world: {}", line());
    } else if *logged == 1001 {
        eprintln!("world: further refusals are counted, not logged");
    }
}

/// Where the world writes and how long it waits.
#[derive(Debug, Clone)]
pub struct WorldOptions {
    /// How long to wait for every robot's greeting.
    pub startup_timeout: Duration,
    /// The first episode round (a resumed training run starts after its checkpoint).
    pub start_round: u64,
}

/// The paper's point masses: the herding model's own integration, with the world's checks.
#[derive(Debug, Clone)]
pub struct IdealArena {
    p: agents::params::HerdingParams,
    state: ArenaState,
}

impl IdealArena {
    /// Caps `v` at `cap` unless it is within rounding of it (a heading of exactly u_l must stay
    /// bit for bit what the model computes).
    fn cap(v: [f64; 2], cap: f64) -> [f64; 2] {
        if v[0] * v[0] + v[1] * v[1] > cap * cap * (1.0 + 1e-9) {
            model::cap_speed(v, cap)
        } else {
            v
        }
    }

    fn step(&mut self, lv: &[[f64; 2]], fv: &[[f64; 2]]) -> usize {
        let mut rejected = 0;
        let p = &self.p;
        let mut go = |pos: &mut [f64; 2], v: [f64; 2], cap: f64| {
            if !(v[0].is_finite() && v[1].is_finite()) {
                rejected += 1;
                return;
            }
            *pos = model::advance(*pos, Self::cap(v, cap), p);
        };
        for (pos, &v) in self.state.leaders.iter_mut().zip(lv) {
            go(pos, v, p.leader_speed);
        }
        for (pos, &v) in self.state.followers.iter_mut().zip(fv) {
            go(pos, v, p.follower_speed_cap());
        }
        rejected
    }
}

/// One arena of the world, in either engine.
pub enum Arena {
    /// rapier2d.
    Rapier(Box<RapierArena>),
    /// The herding model's point masses.
    Ideal(Box<IdealArena>),
}

impl Arena {
    /// An arena of `scenario`'s engine.
    pub fn new(scenario: &Scenario) -> Self {
        let p = &scenario.herding;
        match scenario.run.engine {
            Engine::Rapier => {
                let cfg = PhysicsConfig { collisions: scenario.run.collisions, substeps: scenario.run.substeps };
                Self::Rapier(Box::new(RapierArena::new(p, cfg, p.leaders, p.followers)))
            }
            Engine::Ideal => Self::Ideal(Box::new(IdealArena {
                p: p.clone(),
                state: ArenaState { leaders: vec![[0.0; 2]; p.leaders], followers: vec![[0.0; 2]; p.followers] },
            })),
        }
    }

    /// Places every robot (the rapier arena first separates overlapping discs).
    pub fn reset(&mut self, s: &ArenaState) {
        match self {
            Self::Rapier(w) => w.reset(s),
            Self::Ideal(w) => w.state = s.clone(),
        }
    }

    /// One tick of the commanded velocities; returns the commands refused as non-finite.
    pub fn step(&mut self, lv: &[[f64; 2]], fv: &[[f64; 2]]) -> usize {
        match self {
            Self::Rapier(w) => w.step(lv, fv).rejected,
            Self::Ideal(w) => w.step(lv, fv),
        }
    }

    /// Where every robot is.
    pub fn state(&self) -> ArenaState {
        match self {
            Self::Rapier(w) => w.state(),
            Self::Ideal(w) => w.state.clone(),
        }
    }
}

fn poses_of(s: &ArenaState) -> impl Iterator<Item = Pose> + '_ {
    s.leaders.iter().chain(s.followers.iter()).map(|p| Pose { x: p[0], y: p[1] })
}

/// Runs the world of `scenario` in run folder `dir` under `names`; returns its statistics.
///
/// `stats` holds what was measured even when the run ends with an error.
pub fn run(
    scenario: &Scenario,
    ns: &Namespace,
    names: &ServiceNames,
    dir: &Path,
    opts: &WorldOptions,
    stats: &mut WorldStats,
) -> Result<(), IpcError> {
    let (result, opened) = match open(scenario, ns, names, stats) {
        Ok((node, fan, ports)) => (serve(scenario, dir, opts, stats, &node, &fan, &ports), Some((node, ports))),
        Err(e) => (Err(e), None),
    };
    if let Err(e) = &result {
        stats.stopped_early = Some(e.to_string());
    }
    // written before the ports go: closing a thousand robots' services takes seconds, and a
    // supervisor that stops the run kills a world still closing them 2 s after its SIGTERM
    let written = write_stats(dir, stats);
    if let Some((node, ports)) = opened {
        let closing = Instant::now();
        drop(ports);
        drop(node);
        eprintln!("world: closed the run's services in {:.2} s", closing.elapsed().as_secs_f64());
    }
    result.and(written)
}

/// Writes `world-stats.json` into the run folder.
fn write_stats(dir: &Path, stats: &WorldStats) -> Result<(), IpcError> {
    let text = serde_json::to_string_pretty(stats).map_err(|e| IpcError(format!("cannot encode the world's statistics: {e}")))?;
    agents::write_atomic(&dir.join("world-stats.json"), text.as_bytes())
        .map_err(|e| IpcError(format!("cannot write world-stats.json: {e}")))
}

/// The world's node, how it wakes the robots ([`FanOut`], [`pin_world`]) and its ports: the
/// run's services, which [`run`] closes only after the statistics are written.
fn open(
    scenario: &Scenario,
    ns: &Namespace,
    names: &ServiceNames,
    stats: &mut WorldStats,
) -> Result<(iceoryx2::prelude::Node<ipc::Svc>, FanOut, WorldPorts), IpcError> {
    let p = &scenario.herding;
    let (leaders, robots, arenas) = (p.leaders, p.leaders + p.followers, scenario.run.arenas);
    let node = ns.node("world")?;
    let fan = FanOut::probe();
    stats.fanout_fifo = fan.fifo();
    stats.world_cpu = pin_world();
    let created = Instant::now();
    let ports = ipc::world_ports(&node, names, ipc::Capacity { robots, poses: arenas * robots, arenas, leaders })?;
    eprintln!("world: created the run's services for {robots} robots in {:.2} s", created.elapsed().as_secs_f64());
    Ok((node, fan, ports))
}

/// The world's part of [`run`] on the opened services: greets the robots, runs every tick.
fn serve(
    scenario: &Scenario,
    dir: &Path,
    opts: &WorldOptions,
    stats: &mut WorldStats,
    node: &iceoryx2::prelude::Node<ipc::Svc>,
    fan: &FanOut,
    ports: &WorldPorts,
) -> Result<(), IpcError> {
    let p = &scenario.herding;
    let (leaders, followers) = (p.leaders, p.followers);
    let robots = leaders + followers;
    let arenas = scenario.run.arenas;
    // the supervisor starts the robots once the services exist
    std::fs::write(dir.join("world.ready"), b"").map_err(|e| IpcError(format!("cannot write world.ready: {e}")))?;
    let io = |what: &str| {
        let what = what.to_string();
        move |e: std::io::Error| IpcError(format!("{what}: {e}"))
    };
    let mut trace = std::io::BufWriter::new(std::fs::File::create(dir.join("trace.jsonl")).map_err(io("cannot create trace.jsonl"))?);
    greet(node, ports, robots, opts.startup_timeout, stats)?;

    let mut worlds: Vec<Arena> = (0..arenas).map(|_| Arena::new(scenario)).collect();
    let realtime = scenario.run.mode == Mode::RealTime;
    let period = Duration::from_secs_f64(1.0 / scenario.run.rate_hz);
    // in real time a command must arrive within its own tick; in lock-step within the deadline
    let deadline = if realtime { period } else { Duration::from_millis(scenario.run.tick_deadline_ms) };
    let (mut lat, mut total) = (vec![], vec![]);
    let mut states: Vec<ArenaState> = vec![];
    let mut got = vec![false; robots];
    let mut ready: Vec<usize> = Vec::with_capacity(robots);
    // the accepted commands of the tick, robot-major (robot r's arena a at r * arenas + a): a
    // few dozen bytes per robot, not a whole Command's room for MAX_ARENAS arenas
    let mut cmds = vec![ArenaCommand::default(); robots * arenas];
    let mut metrics = Metrics { p: p.clone(), prev_j: vec![f64::NAN; arenas], prev_tick: (f64::NAN, f64::NAN) };
    let mut tick: u64 = opts.start_round * p.horizon as u64;
    let rounds = if scenario.run.training { scenario.train.episodes.div_ceil(arenas) as u64 } else { scenario.run.episodes as u64 };
    'rounds: for round in opts.start_round..rounds {
        states.clear();
        for (a, w) in worlds.iter_mut().enumerate() {
            let episode = round * arenas as u64 + a as u64;
            let start = if scenario.run.training {
                agents::train::train_start(p, &scenario.train, scenario.seed, episode)
            } else {
                agents::eval::eval_start(p, scenario.seed, episode)
            };
            w.reset(&start);
            states.push(w.state());
        }
        let starts: Vec<f64> = states.iter().map(|s| model::mean_cost(&s.followers, p.anchor)).collect();
        let traced = round.is_multiple_of(scenario.run.trace_every as u64) || round + 1 == rounds;
        for t in 0..p.horizon {
            let t0 = Instant::now();
            let header = StateHeader {
                version: MSG_VERSION,
                flags: if t == 0 { FLAG_EPISODE_START } else { 0 },
                tick,
                round,
                episode_tick: t as u32,
                arenas: arenas as u32,
                leaders: leaders as u32,
                followers: followers as u32,
            };
            for_recorder(metrics.publish(ports, &header, &states, stats));
            publish(ports, fan, header, &states)?;
            got.iter_mut().for_each(|g| *g = false);
            let mut missing = robots;
            let until = t0 + deadline;
            while missing > 0 {
                let now = Instant::now();
                if now >= until {
                    break;
                }
                if ipc::terminated(node) {
                    stats.stopped_early = Some("terminated by signal".into());
                    break 'rounds;
                }
                ports.wait_commands((until - now).min(Duration::from_millis(100)), &mut ready)?;
                stats.exchange_wakes += 1;
                for sample in ports.commands(&ready) {
                    let c = sample.user_header();
                    match check_command(c, sample.payload().len(), tick, robots, arenas) {
                        Verdict::Accept(r) if !got[r] => {
                            got[r] = true;
                            cmds[r * arenas..(r + 1) * arenas].copy_from_slice(&sample.payload()[..arenas]);
                            missing -= 1;
                        }
                        Verdict::Stale => {
                            if c.tick != HELLO_TICK {
                                stats.stale_commands += 1;
                                log_refusal(&mut stats.logged, || {
                                    format!("tick {tick}: dropped the late command of robot {} for tick {}", c.robot, c.tick)
                                });
                            }
                        }
                        // a second command for the tick, or a malformed one
                        Verdict::Accept(r) => {
                            stats.rejected_commands += 1;
                            log_refusal(&mut stats.logged, || format!("tick {tick}: refused a second command of robot {r}"));
                        }
                        Verdict::Reject => {
                            stats.rejected_commands += 1;
                            log_refusal(&mut stats.logged, || {
                                format!("tick {tick}: refused a command (version {}, robot {}, tick {}, {} arenas): wrong version, unknown robot or future tick", c.version, c.robot, c.tick, c.arenas)
                            });
                        }
                    }
                }
            }
            let exchange_us = t0.elapsed().as_secs_f64() * 1e6;
            lat.push(exchange_us);
            for_recorder(publish_headings(ports, &header, &got[..leaders], &cmds[..leaders * arenas]));
            stats.deadline_misses += missing as u64;
            // apply, step, trace
            let mut lv = vec![[0.0; 2]; leaders];
            let mut fv = vec![[0.0; 2]; followers];
            for (a, w) in worlds.iter_mut().enumerate() {
                let mut actions = vec![-1i64; leaders];
                for r in 0..robots {
                    let v = if got[r] { cmds[r * arenas + a].velocity } else { [0.0, 0.0] };
                    if r < leaders {
                        lv[r] = v;
                        actions[r] = if got[r] { cmds[r * arenas + a].heading as i64 } else { -1 };
                    } else {
                        fv[r - leaders] = v;
                    }
                }
                let bad = w.step(&lv, &fv) as u64;
                if bad > 0 {
                    stats.rejected_commands += bad;
                    log_refusal(&mut stats.logged, || {
                        format!("tick {tick}: arena {a}: refused {bad} non-finite velocity command(s); those robots held still")
                    });
                }
                let next = w.state();
                if traced {
                    let line = TraceLine {
                        arena: Some(a),
                        episode: round * arenas as u64 + a as u64,
                        tick: t,
                        leaders: states[a].leaders.clone(),
                        followers: states[a].followers.clone(),
                        actions,
                        reward: model::reward(&states[a], &next, p),
                    };
                    let text = serde_json::to_string(&line).map_err(|e| IpcError(format!("trace line: {e}")))?;
                    writeln!(trace, "{text}").map_err(io("writing trace.jsonl"))?;
                }
                states[a] = next;
            }
            // a line per tick reaches the disk: an interrupted run keeps its trace
            if traced {
                trace.flush().map_err(io("writing trace.jsonl"))?;
            }
            tick += 1;
            stats.ticks = tick;
            let total_us = t0.elapsed().as_secs_f64() * 1e6;
            total.push(total_us);
            metrics.prev_tick = (exchange_us, total_us);
            if realtime {
                // a fixed rate: sleep (block) until the next tick is due
                if let Some(rest) = period.checked_sub(t0.elapsed()) {
                    std::thread::sleep(rest);
                } else {
                    stats.overruns += 1;
                }
            }
        }
        // the end of the episode: leaders close their last transition with it
        let end = StateHeader {
            version: MSG_VERSION,
            flags: FLAG_EPISODE_END,
            tick,
            round,
            episode_tick: p.horizon as u32,
            arenas: arenas as u32,
            leaders: leaders as u32,
            followers: followers as u32,
        };
        for_recorder(metrics.publish(ports, &end, &states, stats));
        publish(ports, fan, end, &states)?;
        for (a, s) in states.iter().enumerate() {
            let chi = model::herded_fraction(&s.followers, p);
            stats.episodes.push(EpisodeMetrics {
                episode: round * arenas as u64 + a as u64,
                arena: a,
                j0: starts[a],
                j_end: model::mean_cost(&s.followers, p.anchor),
                chi,
                success: chi == 1.0,
            });
        }
        stats.rounds = round + 1 - opts.start_round;
    }
    // tell the robots to stop
    let header = StateHeader {
        version: MSG_VERSION,
        flags: FLAG_STOP,
        tick,
        arenas: arenas as u32,
        leaders: leaders as u32,
        followers: followers as u32,
        ..Default::default()
    };
    for_recorder(metrics.publish(ports, &header, &states, stats));
    publish(ports, fan, header, &states)?;
    stats.tick_latency_us = Percentiles::of(&mut lat);
    stats.tick_total_us = Percentiles::of(&mut total);
    Ok(())
}

/// What the world remembers between its metrics samples.
struct Metrics {
    p: agents::params::HerdingParams,
    /// J of each arena's last published state (NaN after an episode's end).
    prev_j: Vec<f64>,
    /// The last tick's exchange and whole duration, us.
    prev_tick: (f64, f64),
}

impl Metrics {
    /// Publishes the metrics of the state `h` of `states` (before the state itself: a recorder
    /// that has the state has its metrics too). Never blocks: the service overflows.
    fn publish(&mut self, ports: &WorldPorts, h: &StateHeader, states: &[ArenaState], stats: &WorldStats) -> Result<(), IpcError> {
        let header = MetricsHeader {
            state: *h,
            prev_latency_us: self.prev_tick.0,
            prev_total_us: self.prev_tick.1,
            deadline_misses: stats.deadline_misses,
            rejected_commands: stats.rejected_commands,
            stale_commands: stats.stale_commands,
        };
        let start = h.flags & FLAG_EPISODE_START != 0;
        let stop = h.flags & FLAG_STOP != 0;
        let mut values = Vec::with_capacity(states.len());
        for (a, s) in states.iter().enumerate() {
            let j = model::mean_cost(&s.followers, self.p.anchor);
            let chi = model::herded_fraction(&s.followers, &self.p);
            let reward = if start || stop { f64::NAN } else { self.prev_j[a] - j };
            self.prev_j[a] = if h.flags & FLAG_EPISODE_END != 0 { f64::NAN } else { j };
            values.push(ArenaMetrics { j, chi, reward });
        }
        let mut sample = ports.metrics.loan_slice_uninit(values.len().max(1)).map_err(ipc::err("loaning a metrics sample"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(|a| values.get(a).copied().unwrap_or_default());
        sample.send().map_err(ipc::err("sending the metrics"))?;
        Ok(())
    }
}

#[derive(Debug, PartialEq)]
enum Verdict {
    /// A command of this robot for this tick.
    Accept(usize),
    /// A late answer to an earlier tick, or a greeting: dropped quietly (the miss was counted).
    Stale,
    /// Wrong version, unknown robot, a tick from the future, too few arenas.
    Reject,
}

/// Checks a command (its header and the number of arenas that came with it) against the tick.
fn check_command(c: &CommandHeader, sent: usize, tick: u64, robots: usize, arenas: usize) -> Verdict {
    if c.tick == HELLO_TICK || c.tick < tick {
        return Verdict::Stale;
    }
    if c.version != MSG_VERSION || c.robot as usize >= robots || c.tick != tick || (c.arenas as usize) < arenas || sent < arenas {
        return Verdict::Reject;
    }
    Verdict::Accept(c.robot as usize)
}

/// What the world publishes for the recorder must never stop the run: a failure is logged
/// (the first ten) and the tick goes on.
fn for_recorder(r: Result<(), IpcError>) {
    static FAILED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    if let Err(e) = r {
        if FAILED.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < 10 {
            eprintln!("world: publishing for the recorder: {e} (the run goes on)");
        }
    }
}

fn publish_frame(ports: &WorldPorts, header: StateHeader, states: &[ArenaState], n: usize) -> Result<(), IpcError> {
    let mut frame = ports.frames.loan_slice_uninit(n).map_err(ipc::err("loaning a frame"))?;
    *frame.user_header_mut() = header;
    let mut poses = states.iter().flat_map(poses_of);
    let frame = frame.write_from_fn(|_| poses.next().unwrap_or_default());
    frame.send().map_err(ipc::err("sending the frame"))?;
    Ok(())
}

/// Publishes the leaders' accepted commands of the tick (for the recorder; never blocks);
/// `cmds` holds each leader's arenas in turn.
fn publish_headings(ports: &WorldPorts, header: &StateHeader, got: &[bool], cmds: &[ArenaCommand]) -> Result<(), IpcError> {
    let n = cmds.len().max(1);
    let arenas = (header.arenas as usize).max(1);
    let sample = ports.headings.loan_slice_uninit(n).map_err(ipc::err("loaning a headings sample"))?;
    let mut sample = sample.write_from_fn(|k| {
        let (r, a) = (k / arenas, k % arenas);
        match cmds.get(k) {
            Some(c) if got.get(r).copied().unwrap_or(false) => {
                LeaderHeading { robot: r as u32, arena: a as u32, heading: c.heading, reserved: 0, values: c.values }
            }
            _ => LeaderHeading { robot: r as u32, arena: a as u32, heading: -1, reserved: 0, values: [f32::NAN; 8] },
        }
    });
    *sample.user_header_mut() = *header;
    sample.send().map_err(ipc::err("sending the headings"))?;
    Ok(())
}

fn publish(ports: &WorldPorts, fan: &FanOut, header: StateHeader, states: &[ArenaState]) -> Result<(), IpcError> {
    let n = states.iter().map(|s| s.leaders.len() + s.followers.len()).sum::<usize>().max(1);
    // the recorder's copy first: a recorder that has a tick's headings has its frame
    for_recorder(publish_frame(ports, header, states, n));
    let mut sample = ports.state.loan_slice_uninit(n).map_err(ipc::err("loaning a state sample"))?;
    *sample.user_header_mut() = header;
    let mut poses = states.iter().flat_map(poses_of);
    let sample = sample.write_from_fn(|_| poses.next().unwrap_or_default());
    sample.send().map_err(ipc::err("sending the state"))?;
    fan.run(|| ports.state_ev.notify()).map_err(ipc::err("notifying the robots"))?;
    Ok(())
}

/// Waits until every robot has greeted (each robot's greeting proves its ports are connected).
fn greet(
    node: &iceoryx2::prelude::Node<ipc::Svc>,
    ports: &WorldPorts,
    robots: usize,
    timeout: Duration,
    stats: &mut WorldStats,
) -> Result<(), IpcError> {
    let start = Instant::now();
    let mut ready = vec![];
    let mut seen = vec![false; robots];
    let mut count = 0;
    while count < robots {
        if start.elapsed() >= timeout {
            let missing: Vec<usize> = (0..robots).filter(|&r| !seen[r]).take(10).collect();
            return Err(IpcError(format!("only {count} of {robots} robots connected within {timeout:?}; missing robots {missing:?}...")));
        }
        if ipc::terminated(node) {
            return Err(IpcError("terminated while waiting for the robots".into()));
        }
        ports.wait_commands(Duration::from_millis(100), &mut ready)?;
        for sample in ports.commands(&ready) {
            let c = sample.user_header();
            if c.tick == HELLO_TICK && c.version == MSG_VERSION && (c.robot as usize) < robots {
                if !seen[c.robot as usize] {
                    seen[c.robot as usize] = true;
                    count += 1;
                }
            } else {
                stats.rejected_commands += 1;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_are_checked_against_the_tick_the_robots_and_the_arenas() {
        let h = |robot, tick, arenas| CommandHeader { version: MSG_VERSION, robot, tick, arenas, reserved: 0 };
        // robot 3 of 10, tick 5, 2 arenas
        assert_eq!(check_command(&h(3, 5, 2), 2, 5, 10, 2), Verdict::Accept(3));
        assert_eq!(check_command(&h(3, 4, 2), 2, 5, 10, 2), Verdict::Stale);
        assert_eq!(check_command(&h(3, HELLO_TICK, 0), 1, 5, 10, 2), Verdict::Stale);
        assert_eq!(check_command(&h(3, 6, 2), 2, 5, 10, 2), Verdict::Reject);
        assert_eq!(check_command(&h(10, 5, 2), 2, 5, 10, 2), Verdict::Reject);
        assert_eq!(check_command(&CommandHeader { version: MSG_VERSION + 1, ..h(3, 5, 2) }, 2, 5, 10, 2), Verdict::Reject);
        // a header that claims more arenas than came with it, or too few of either
        assert_eq!(check_command(&h(3, 5, 2), 1, 5, 10, 2), Verdict::Reject);
        assert_eq!(check_command(&h(3, 5, 1), 2, 5, 10, 2), Verdict::Reject);
    }
}
