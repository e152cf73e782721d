//! The hidden subcommands the supervisor starts: the world, a robot, the learner, and the echo
//! of `swarm bench ipc`. Each writes its statistics into the run folder, whatever happened.

use super::CliError;
use crate::child::ChildArgs;
use crate::rundir::{LearnerStats, RobotStats, RunDir, WorldStats};
use crate::scenario::Scenario;
use crate::transport::{Namespace, ServiceNames};
use anyhow::anyhow;

/// The run a child belongs to: its folder, scenario, namespace and service names.
fn open(a: &ChildArgs) -> Result<(RunDir, Scenario, Namespace, ServiceNames), CliError> {
    // each line with its UTC time stamp (`swarm logs` merges the files by it) and level
    super::init_logging("info", true);
    let dir = RunDir::new(&a.run_dir);
    let s = Scenario::load(Some(&dir.scenario()))?;
    let ns = Namespace::new(&a.ns)?;
    Ok((dir, s, ns, ServiceNames::new(a.prefix.clone())))
}

/// `swarm world`: the world process (it writes world-stats.json itself, before it closes its
/// services).
pub fn world(a: ChildArgs) -> Result<(), CliError> {
    let (dir, s, ns, names) = open(&a)?;
    let opts =
        crate::world::WorldOptions { startup_timeout: std::time::Duration::from_millis(a.startup_timeout_ms), start_round: a.start_round };
    let mut stats = WorldStats::default();
    Ok(crate::world::run(&s, &ns, &names, &dir, &opts, &mut stats)?)
}

/// `swarm robot --id N`: a robot process; `robot<N>-stats.json` is written even when it fails.
pub fn robot(a: ChildArgs) -> Result<(), CliError> {
    let (dir, s, ns, names) = open(&a)?;
    let id = a.id.ok_or_else(|| anyhow!("a robot needs --id"))?;
    let mut stats = RobotStats::default();
    let result = crate::robot::run(&s, &ns, &names, id, a.incarnation, &mut stats);
    RunDir::write(&dir.robot_stats(id), serde_json::to_string(&stats)?.as_bytes())?;
    result.map_err(|e| anyhow!("robot {id}: {e}"))
}

/// `swarm learner`: the learner process; `learner-stats.json` is written even when it fails.
pub fn learner(a: ChildArgs) -> Result<(), CliError> {
    let (dir, s, ns, names) = open(&a)?;
    let mut stats = LearnerStats::default();
    let result = crate::learner::run(&s, &ns, &names, &dir, a.resume.as_deref(), a.incarnation as u64, &mut stats);
    RunDir::write_json(&dir.learner_stats(), &stats)?;
    result.map_err(|e| anyhow!("learner: {e}"))
}

/// `swarm echo`: the echo side of `swarm bench ipc`'s raw round trip.
pub fn echo(a: ChildArgs) -> Result<(), CliError> {
    let ns = Namespace::new(&a.ns)?;
    crate::bench::ipc::echo(&ns, &ServiceNames::new(a.prefix))
}
