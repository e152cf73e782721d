//! `swarm run`: launch a swarm.

use super::flags::{self, Build};
use super::print::print_summary;
use super::{CliError, RecordArgs, ScenarioArg};
use agents::policy::PolicySpec;
use clap::Args;
use std::path::PathBuf;

/// The arguments of `swarm run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    #[arg(long, help = super::policy_help(POLICY), long_help = super::policy_long_help(POLICY))]
    policy: Option<PolicySpec>,
    /// Episodes, all arenas together: a multiple of the arenas, each round playing every arena
    /// once (default: the scenario's run.episodes rounds).
    #[arg(long, value_parser = flags::field::<usize>("run.episodes"))]
    episodes: Option<usize>,
    /// Arenas B served by the same processes each tick (default: the scenario's run.arenas).
    #[arg(long, value_parser = flags::field::<usize>("run.arenas"))]
    arenas: Option<usize>,
    /// Seed (default: the scenario's). Arena a of round r starts from evaluation start r*B + a.
    #[arg(long, value_parser = flags::field::<u64>("seed"))]
    seed: Option<u64>,
    #[command(flatten)]
    world: super::world::WorldArgs,
    /// Run folder (default: runs/<name>-<time>-<tag>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the run's summary as one JSON object (summary.json) instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    record: RecordArgs,
}

const POLICY: &str = "The leaders' policy (default: the scenario's run.policy)";

/// The scenario of `swarm run` with `a`'s flags applied, validated.
pub fn run_scenario(a: &RunArgs) -> Result<(crate::scenario::Scenario, crate::supervisor::RecordOptions), CliError> {
    let mut b = a.scenario.read()?;
    b.set("policy", "run.policy", a.policy.clone(), |s, p| s.run.policy = p);
    b.set("arenas", "run.arenas", a.arenas, |s, v| s.run.arenas = v);
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    set_total_episodes(&mut b, a.episodes)?;
    a.world.apply(&mut b);
    let record = a.record.apply(b.scenario());
    Ok((b.check()?, record))
}

/// `--episodes N` of `swarm run`: N episodes over the arenas, N / arenas rounds.
fn set_total_episodes(b: &mut Build, episodes: Option<usize>) -> Result<(), CliError> {
    let Some(n) = episodes else { return Ok(()) };
    // an arena count out of range is refused by the validation that follows
    let arenas = b.scenario().run.arenas.max(1);
    if n % arenas != 0 {
        let below = n / arenas * arenas;
        let lower = if below > 0 { format!("{below} or ") } else { String::new() };
        anyhow::bail!(
            "--episodes {n}: each round plays every one of the {arenas} arenas once, so the episodes are a multiple of {arenas} ({lower}{})",
            below + arenas
        );
    }
    b.set("episodes", "run.episodes", Some(n), |s, n| s.run.episodes = n / arenas);
    Ok(())
}

/// `swarm run`.
pub fn run(a: RunArgs) -> Result<(), CliError> {
    let (s, record) = run_scenario(&a)?;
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
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}
