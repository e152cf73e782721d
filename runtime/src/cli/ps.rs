//! `swarm ps`: the swarms running on this host.

use super::CliError;
use crate::live::observe::{Observer, Service};
use crate::live::{ProcessTable, RunInfo};
use crate::rundir::RunDir;
use clap::Args;
use std::time::{Duration, Instant};

/// The arguments of `swarm ps`.
#[derive(Debug, Args)]
pub struct PsArgs {
    /// One JSON object per run, one a line.
    #[arg(long)]
    pub json: bool,
}

/// What `swarm ps` says of a run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunRow {
    /// The registry's entry.
    #[serde(flatten)]
    pub info: RunInfo,
    /// The newest tick the world published (`None`: none within 300 ms).
    pub tick: Option<u64>,
    /// Children alive.
    pub alive: usize,
    /// Children in all.
    pub processes: usize,
    /// Restarts so far.
    pub restarts: u64,
    /// The robot hosts its robots run on beside this one (`[hosts]`), by name.
    pub hosts: Vec<String>,
}

/// The newest tick of the run's metrics within `wait`.
fn latest_tick(info: &RunInfo, wait: Duration) -> Option<u64> {
    let obs = Observer::open(info, Service::Metrics, Duration::ZERO).ok()?;
    let until = Instant::now() + wait;
    let mut tick = None;
    while Instant::now() < until {
        if let Some(last) = obs.drain().ok()?.last() {
            tick = last["tick"].as_u64();
        }
        if tick.is_some() || !obs.pause(Duration::from_millis(20)) {
            break;
        }
    }
    tick
}

/// The row of a running run.
pub fn row(info: RunInfo) -> RunRow {
    let table: ProcessTable = RunDir::read_or_default(&RunDir::new(&info.run_dir).processes());
    let tick = latest_tick(&info, Duration::from_millis(300));
    RunRow { tick, alive: table.alive(), processes: table.processes.len(), restarts: table.restarts, hosts: table.hosts(), info }
}

/// `swarm ps`.
pub fn ps(a: PsArgs) -> Result<(), CliError> {
    let rows: Vec<RunRow> = crate::live::running().into_iter().map(row).collect();
    if a.json {
        for r in &rows {
            println!("{}", serde_json::to_string(r)?);
        }
        return Ok(());
    }
    if rows.is_empty() {
        println!("no swarm runs on this host");
        return Ok(());
    }
    println!(
        "{:<8} {:<8} {:<16} {:<16} {:>10} {:>9} {:>8}  {:<12} FOLDER",
        "PID", "COMMAND", "SCENARIO", "STARTED (UTC)", "TICK", "ALIVE", "RESTARTS", "HOSTS"
    );
    for r in rows {
        let tick = r.tick.map_or("-".to_string(), |t| t.to_string());
        println!(
            "{:<8} {:<8} {:<16} {:<16} {:>10} {:>9} {:>8}  {:<12} {}",
            r.info.pid,
            r.info.command,
            r.info.scenario,
            r.info.started,
            tick,
            format!("{}/{}", r.alive, r.processes),
            r.restarts,
            std::iter::once("local".to_string()).chain(r.hosts).collect::<Vec<_>>().join(","),
            r.info.run_dir.display()
        );
    }
    Ok(())
}
