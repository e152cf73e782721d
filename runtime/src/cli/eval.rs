//! `swarm eval`: a policy on the held-out starts.

use super::flags;
use super::print::print_report;
use super::{CliError, ScenarioArg};
use crate::progress::Progress;
use agents::eval::{evaluate_with, EvalConfig};
use agents::policy::PolicySpec;
use clap::Args;

/// The arguments of `swarm eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    #[arg(long, help = super::policy_help(POLICY), long_help = super::policy_long_help(POLICY))]
    policy: PolicySpec,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 1000, value_parser = flags::at_least_one::<usize>)]
    episodes: usize,
    /// Horizon T of each episode (default: the scenario's herding.horizon).
    #[arg(long, value_parser = flags::field::<usize>("herding.horizon"))]
    horizon: Option<usize>,
    /// Seed of the evaluation stream, disjoint from every training stream (default: the
    /// scenario's; `swarm run` starts its episodes from the same stream).
    #[arg(long, value_parser = flags::field::<u64>("seed"))]
    seed: Option<u64>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

const POLICY: &str = "The policy evaluated";

/// `swarm eval`.
pub fn eval(a: EvalArgs) -> Result<(), CliError> {
    let mut b = a.scenario.read()?;
    b.set("policy", "run.policy", Some(a.policy.clone()), |s, p| s.run.policy = p);
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    let s = b.check()?;
    let mut policy = s.leader_policy().map_err(anyhow::Error::msg)?;
    let mut bar = Progress::new(a.episodes as u64, "episodes");
    let config = EvalConfig { episodes: a.episodes, horizon: a.horizon.unwrap_or(s.herding.horizon), seed: s.seed };
    let r = evaluate_with(&s.herding, policy.as_mut(), &config, |n| {
        if !a.json && (n % 10 == 0 || n == a.episodes) {
            bar.update(n as u64, "");
        }
    });
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print_report(&a.policy.to_string(), &r);
    }
    Ok(())
}
