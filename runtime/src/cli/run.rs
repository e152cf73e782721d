//! `swarm run`: launch a swarm.

use super::print::print_summary;
use super::{override_common, CliError, EngineArg, RecordArgs, ScenarioArg};
use agents::policy::PolicySpec;
use clap::Args;
use std::path::PathBuf;

/// The arguments of `swarm run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// The leaders' policy: random, greedy, one-step, drive, plan, plan:DEPTHxHOLD or a Q-file.
    #[arg(long)]
    policy: Option<PolicySpec>,
    /// Episodes per arena (default: the scenario's).
    #[arg(long)]
    episodes: Option<usize>,
    /// Arenas B served by the same processes each tick (default: the scenario's).
    #[arg(long)]
    arenas: Option<usize>,
    /// Seed (default: the scenario's). Arena a of round r starts from evaluation start r*B + a.
    #[arg(long)]
    seed: Option<u64>,
    /// Robot discs collide (on) or are points (off); walls always hold.
    #[arg(long, value_parser = ["on", "off"])]
    collisions: Option<String>,
    /// The world's integrator (default: the scenario's, rapier).
    #[arg(long, value_enum)]
    engine: Option<EngineArg>,
    /// Run folder (default: runs/<name>-<time>-<tag>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    record: RecordArgs,
}

/// `swarm run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let mut s = a.scenario.load()?;
    if let Some(p) = a.policy {
        s.run.policy = p;
    }
    override_common(&mut s, a.arenas, a.seed);
    if let Some(e) = a.episodes {
        s.run.episodes = e;
    }
    if let Some(c) = a.collisions {
        s.run.collisions = c == "on";
    }
    if let Some(e) = a.engine {
        s.run.engine = e.into();
    }
    let record = a.record.apply(&mut s);
    s.validate()?;
    let exe = super::current_exe()?;
    let launch = crate::supervisor::Launch {
        scenario: s,
        out: a.out,
        exe,
        startup_timeout: std::time::Duration::from_secs(60),
        resume: None,
        on_progress: None,
        on_tick: None,
        record,
        command: "run".into(),
    };
    let summary = crate::supervisor::run(launch)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}
