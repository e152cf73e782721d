//! The world process: owns one arena per batched arena ([`engine`]: rapier2d discs or the
//! paper's point masses) and the clock. Each tick ([`tick`]) it publishes the state of every
//! arena ([`publish`]), waits for every robot's command or the deadline, checks them
//! ([`commands`]), applies them, steps the arenas and writes the trace. [`wake`] is how it
//! runs on the machine (pinned, SCHED_FIFO while it wakes the robots).

pub mod commands;
pub mod engine;
pub mod publish;
pub mod tick;
pub mod wake;

pub use wake::{allowed_cpus, pin_world, FanOut};

use crate::rundir::{RunDir, RunDirError, WorldStats};
use crate::scenario::Scenario;
use crate::transport::{self as ipc, IpcError, Namespace, ServiceNames, WorldPorts};
use std::time::{Duration, Instant};

/// Why the world stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
    /// A file of the run folder could not be written.
    #[error(transparent)]
    RunDir(#[from] RunDirError),
    /// Not every robot greeted in time.
    #[error("only {count} of {robots} robots connected within {timeout:?}; missing robots {missing:?}...")]
    RobotsMissing {
        /// Robots that greeted.
        count: usize,
        /// Robots of the scenario.
        robots: usize,
        /// How long the world waited.
        timeout: Duration,
        /// The first ten that did not.
        missing: Vec<usize>,
    },
    /// SIGINT or SIGTERM while the world waited for the robots.
    #[error("terminated while waiting for the robots")]
    Interrupted,
}

/// Where the world writes and how long it waits.
#[derive(Debug, Clone)]
pub struct WorldOptions {
    /// How long to wait for every robot's greeting.
    pub startup_timeout: Duration,
    /// The first episode round (a resumed training run starts after its checkpoint).
    pub start_round: u64,
}

/// Runs the world of `scenario` in run folder `dir` under `names`; returns its statistics.
///
/// `stats` holds what was measured even when the run ends with an error.
pub fn run(
    scenario: &Scenario,
    ns: &Namespace,
    names: &ServiceNames,
    dir: &RunDir,
    opts: &WorldOptions,
    stats: &mut WorldStats,
) -> Result<(), WorldError> {
    let (result, opened) = match open(scenario, ns, names, stats) {
        Ok((node, fan, ports)) => (tick::serve(scenario, dir, opts, stats, &node, &fan, &ports), Some((node, ports))),
        Err(e) => (Err(e.into()), None),
    };
    if let Err(e) = &result {
        stats.stopped_early = Some(e.to_string());
    }
    // written before the ports go: closing a thousand robots' services takes seconds, and a
    // supervisor that stops the run kills a world still closing them 2 s after its SIGTERM
    let written = RunDir::write_json(&dir.world_stats(), stats);
    if let Some((node, ports)) = opened {
        let closing = Instant::now();
        drop(ports);
        drop(node);
        tracing::info!("world: closed the run's services in {:.2} s", closing.elapsed().as_secs_f64());
    }
    result?;
    Ok(written?)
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
    tracing::info!("world: created the run's services for {robots} robots in {:.2} s", created.elapsed().as_secs_f64());
    Ok((node, fan, ports))
}
