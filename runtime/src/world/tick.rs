//! The world's tick loop: every round resets the arenas to their episode's start; every tick
//! publishes the states, collects the commands until the deadline, steps the arenas and
//! writes the trace; an episode's end and the run's stop are published like a state.

use super::commands::{check_command, log_refusal, Verdict};
use super::publish::{for_recorder, publish, publish_arrivals, publish_headings, Metrics};
use super::wake::FanOut;
use super::{WorldError, WorldOptions};
use crate::msg::{ArenaCommand, StateHeader, FLAG_EPISODE_END, FLAG_EPISODE_START, FLAG_STOP, HELLO_TICK, MSG_VERSION};
use crate::rundir::{EpisodeMetrics, Percentiles, RunDir, RunDirError, TraceLine, WorldStats};
use crate::scenario::{Mode, Scenario};
use crate::transport::{self as ipc, IpcError, WorldPorts};
use agents::model::{self, ArenaState, HerdingParams, Vec2, World};
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The world's part of [`super::run`] on the opened services: greets the robots, runs every tick.
pub(super) fn serve(
    scenario: &Scenario,
    dir: &RunDir,
    opts: &WorldOptions,
    stats: &mut WorldStats,
    node: &iceoryx2::prelude::Node<ipc::Svc>,
    fan: &FanOut,
    ports: &WorldPorts,
) -> Result<(), WorldError> {
    // 90 lines: the loop is the tick protocol of ARCHITECTURE.md ("The tick") in its order,
    // top to bottom; what is not the sequence itself is in the functions below
    let p = &scenario.herding;
    let (leaders, robots, arenas) = (p.leaders, p.leaders + p.followers, scenario.run.arenas);
    // the supervisor starts the robots once the services exist
    RunDir::write(&dir.world_ready(), b"")?;
    let mut trace = Trace::create(dir.trace())?;
    greet(node, ports, robots, opts.startup_timeout, stats)?;

    let make = scenario.worlds();
    let mut worlds: Vec<Box<dyn World>> = (0..arenas).map(|_| make.make(p)).collect();
    let realtime = scenario.run.mode == Mode::RealTime;
    let period = Duration::from_secs_f64(1.0 / scenario.run.rate_hz);
    // in real time a command must arrive within its own tick; in lock-step within the deadline
    let deadline = if realtime { period } else { Duration::from_millis(scenario.run.tick_deadline_ms) };
    let (mut lat, mut total) = (vec![], vec![]);
    let mut states: Vec<ArenaState> = vec![];
    let mut ex = Exchange::new(robots, arenas);
    let mut metrics = Metrics::new(p, arenas);
    let mut tick: u64 = opts.start_round * p.horizon as u64;
    let rounds = if scenario.run.training { scenario.train.episodes.div_ceil(arenas) as u64 } else { scenario.run.episodes as u64 };
    'rounds: for round in opts.start_round..rounds {
        reset(scenario, round, &mut worlds, &mut states);
        // each arena's world this episode (the scenario's, with its own anchor when it draws one
        // per episode), derived once a round
        let episode_worlds: Vec<HerdingParams> = (0..arenas).map(|a| scenario.episode_world(round, a).into_owned()).collect();
        metrics.anchors.clear();
        metrics.anchors.extend(episode_worlds.iter().map(|w| w.anchor));
        let starts: Vec<f64> = states.iter().zip(&episode_worlds).map(|(s, w)| model::mean_cost(&s.followers, w.anchor)).collect();
        let traced = round.is_multiple_of(scenario.run.trace_every as u64) || round + 1 == rounds;
        for t in 0..p.horizon {
            let t0 = Instant::now();
            let header = state_header(scenario, if t == 0 { FLAG_EPISODE_START } else { 0 }, tick, round, t as u32);
            for_recorder(metrics.publish(ports, &header, &states, stats));
            publish(ports, fan, header, &states, &worlds)?;
            let Some(missing) = ex.collect(node, ports, tick, t0, t0 + deadline, stats)? else {
                stats.stopped_early = Some("terminated by signal".into());
                break 'rounds;
            };
            let exchange_us = t0.elapsed().as_secs_f64() * 1e6;
            lat.push(exchange_us);
            for_recorder(publish_headings(ports, &header, &ex.got[..leaders], &ex.cmds[..leaders * arenas]));
            for_recorder(publish_arrivals(ports, &header, &ex.arrived));
            stats.deadline_misses += missing as u64;
            let mut lines = vec![];
            let trace_to = traced.then_some(&mut lines).map(|l| (l, round, t, &episode_worlds[..]));
            ex.apply(scenario, tick, &mut worlds, &mut states, stats, trace_to);
            // a line per tick reaches the disk: an interrupted run keeps its trace
            if traced {
                trace.write(&lines)?;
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
        let end = state_header(scenario, FLAG_EPISODE_END, tick, round, p.horizon as u32);
        for_recorder(metrics.publish(ports, &end, &states, stats));
        publish(ports, fan, end, &states, &worlds)?;
        for (a, (s, pe)) in states.iter().zip(&episode_worlds).enumerate() {
            let chi = model::herded_fraction(&s.followers, pe);
            stats.episodes.push(EpisodeMetrics {
                episode: round * arenas as u64 + a as u64,
                arena: a,
                j0: starts[a],
                j_end: model::mean_cost(&s.followers, pe.anchor),
                chi,
                success: chi == 1.0,
            });
        }
        stats.rounds = round + 1 - opts.start_round;
    }
    // tell the robots to stop
    let header = state_header(scenario, FLAG_STOP, tick, 0, 0);
    for_recorder(metrics.publish(ports, &header, &states, stats));
    publish(ports, fan, header, &states, &worlds)?;
    stats.tick_latency_us = Percentiles::of(&mut lat);
    stats.tick_total_us = Percentiles::of(&mut total);
    Ok(())
}

/// The header of a state of `scenario`.
fn state_header(scenario: &Scenario, flags: u32, tick: u64, round: u64, episode_tick: u32) -> StateHeader {
    let p = &scenario.herding;
    StateHeader {
        version: MSG_VERSION,
        flags,
        tick,
        round,
        episode_tick,
        arenas: scenario.run.arenas as u32,
        leaders: p.leaders as u32,
        followers: p.followers as u32,
    }
}

/// Resets every arena to its episode's start in round `round`; `states` becomes their states.
fn reset(scenario: &Scenario, round: u64, worlds: &mut [Box<dyn World>], states: &mut Vec<ArenaState>) {
    let (p, arenas) = (&scenario.herding, worlds.len() as u64);
    states.clear();
    for (a, w) in worlds.iter_mut().enumerate() {
        let episode = round * arenas + a as u64;
        // each start in its episode's world (`Scenario::episode_world`)
        let start = if scenario.run.training {
            agents::learn::train_start(p, &scenario.train, scenario.seed, episode)
        } else {
            agents::eval::eval_start(p, scenario.seed, episode)
        };
        w.reset(&start);
        states.push(w.state());
    }
}

/// `trace.jsonl`, flushed after every tick.
struct Trace {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
}

impl Trace {
    fn create(path: PathBuf) -> Result<Self, RunDirError> {
        let file = std::fs::File::create(&path).map_err(|source| RunDirError::Io { what: "create", path: path.clone(), source })?;
        Ok(Self { path, out: std::io::BufWriter::new(file) })
    }

    fn write(&mut self, lines: &[TraceLine]) -> Result<(), RunDirError> {
        let io = |source| RunDirError::Io { what: "write", path: self.path.clone(), source };
        for line in lines {
            let text = serde_json::to_string(line).map_err(|e| RunDirError::Malformed { path: self.path.clone(), why: e.to_string() })?;
            writeln!(self.out, "{text}").map_err(io)?;
        }
        self.out.flush().map_err(io)
    }
}

/// The commands of one tick: which robots answered, and their commands.
struct Exchange {
    robots: usize,
    arenas: usize,
    got: Vec<bool>,
    ready: Vec<usize>,
    /// The accepted commands of the tick, robot-major (robot r's arena a at r * arenas + a): a
    /// few dozen bytes per robot, not a whole Command's room for MAX_ARENAS arenas.
    cmds: Vec<ArenaCommand>,
    /// Per robot, us from the tick's start to the wake-up that brought its command (NaN: none).
    arrived: Vec<f32>,
}

impl Exchange {
    fn new(robots: usize, arenas: usize) -> Self {
        Self {
            robots,
            arenas,
            got: vec![false; robots],
            ready: Vec::with_capacity(robots),
            cmds: vec![ArenaCommand::default(); robots * arenas],
            arrived: vec![f32::NAN; robots],
        }
    }

    /// Collects the commands of tick `tick` (begun at `start`) until every robot answered or
    /// `until`; the robots that did not answer, or `None` when the world was asked to stop.
    fn collect(
        &mut self,
        node: &iceoryx2::prelude::Node<ipc::Svc>,
        ports: &WorldPorts,
        tick: u64,
        start: Instant,
        until: Instant,
        stats: &mut WorldStats,
    ) -> Result<Option<usize>, IpcError> {
        let (robots, arenas) = (self.robots, self.arenas);
        self.got.iter_mut().for_each(|g| *g = false);
        self.arrived.fill(f32::NAN);
        let mut missing = robots;
        while missing > 0 {
            let now = Instant::now();
            if now >= until {
                break;
            }
            if ipc::terminated(node) {
                return Ok(None);
            }
            ports.wait_commands((until - now).min(Duration::from_millis(100)), &mut self.ready)?;
            stats.exchange_wakes += 1;
            // one clock reading per wake-up, not per command: what it brought came before it
            let arrived = start.elapsed().as_secs_f32() * 1e6;
            for sample in ports.commands(&self.ready) {
                let c = sample.user_header();
                match check_command(c, sample.payload().len(), tick, robots, arenas) {
                    Verdict::Accept(r) if !self.got[r] => {
                        self.got[r] = true;
                        self.arrived[r] = arrived;
                        self.cmds[r * arenas..(r + 1) * arenas].copy_from_slice(&sample.payload()[..arenas]);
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
        Ok(Some(missing))
    }

    /// Applies the tick's commands to every arena (a robot without one holds still) and steps
    /// it; `states` becomes the next states. With `trace` = (lines, round, episode tick, each
    /// arena's world this episode), a trace line per arena, its reward in its arena's world.
    /// A world heavier than the ideal model's points (rapier's discs, unicycles) steps its
    /// arenas on rayon's threads: they are independent, and the robots wait for the states.
    fn apply(
        &self,
        scenario: &Scenario,
        tick: u64,
        worlds: &mut [Box<dyn World>],
        states: &mut [ArenaState],
        stats: &mut WorldStats,
        mut trace: Option<(&mut Vec<TraceLine>, u64, usize, &[HerdingParams])>,
    ) {
        let p = &scenario.herding;
        let (leaders, robots, arenas) = (p.leaders, self.robots, self.arenas);
        // each arena's commands: leaders' and followers' velocities, the leaders' headings
        let commands: Vec<ArenaCommands> = (0..arenas)
            .map(|a| {
                let v = |r: usize| if self.got[r] { self.cmds[r * arenas + a].velocity } else { [0.0, 0.0] };
                let actions = (0..leaders).map(|r| if self.got[r] { self.cmds[r * arenas + a].heading as i64 } else { -1 }).collect();
                ((0..leaders).map(v).collect(), (leaders..robots).map(v).collect(), actions)
            })
            .collect();
        let traced = trace.is_some();
        let step = |(w, (lv, fv, _)): (&mut Box<dyn World>, &ArenaCommands)| {
            let headings = if traced { w.headings() } else { None };
            let bad = w.step(lv, fv) as u64;
            (headings, bad, w.state())
        };
        let stepped: Vec<(Option<Vec<f64>>, u64, ArenaState)> = if arenas > 1 && scenario.worlds_are_heavy() {
            use rayon::prelude::*;
            worlds.par_iter_mut().zip(&commands).map(step).collect()
        } else {
            worlds.iter_mut().zip(&commands).map(step).collect()
        };
        for (a, ((headings, bad, next), (_, _, actions))) in stepped.into_iter().zip(commands).enumerate() {
            if bad > 0 {
                stats.rejected_commands += bad;
                log_refusal(&mut stats.logged, || {
                    format!("tick {tick}: arena {a}: refused {bad} non-finite velocity command(s); those robots held still")
                });
            }
            if let Some((lines, round, t, episode_worlds)) = trace.as_mut() {
                let pe = &episode_worlds[a];
                lines.push(TraceLine {
                    arena: Some(a),
                    episode: *round * arenas as u64 + a as u64,
                    tick: *t,
                    leaders: states[a].leaders.clone(),
                    followers: states[a].followers.clone(),
                    actions,
                    reward: model::reward(&states[a], &next, pe),
                    headings,
                    anchor: p.goal_conditioned().then_some(pe.anchor),
                });
            }
            states[a] = next;
        }
    }
}

/// One arena's commands of a tick: the leaders' and the followers' velocities, the leaders'
/// headings (-1 for a leader without a command).
type ArenaCommands = (Vec<Vec2>, Vec<Vec2>, Vec<i64>);

/// Waits until every robot has greeted (each robot's greeting proves its ports are connected).
fn greet(
    node: &iceoryx2::prelude::Node<ipc::Svc>,
    ports: &WorldPorts,
    robots: usize,
    timeout: Duration,
    stats: &mut WorldStats,
) -> Result<(), WorldError> {
    let start = Instant::now();
    let mut ready = vec![];
    let mut seen = vec![false; robots];
    let mut count = 0;
    while count < robots {
        if start.elapsed() >= timeout {
            let missing: Vec<usize> = (0..robots).filter(|&r| !seen[r]).take(10).collect();
            return Err(WorldError::RobotsMissing { count, robots, timeout, missing });
        }
        if ipc::terminated(node) {
            return Err(WorldError::Interrupted);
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
