//! `swarm eval`: a policy on the held-out starts.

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
    /// random, greedy (= one-step, the known-model baseline), drive, plan, plan:DEPTHxHOLD, or a Q-file path.
    #[arg(long)]
    pub policy: PolicySpec,
    /// Evaluation episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Horizon T of each episode.
    #[arg(long, default_value_t = 100)]
    horizon: usize,
    /// Seed of the evaluation stream (disjoint from every training stream).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

/// `swarm eval`.
pub fn eval(a: EvalArgs) -> Result<(), CliError> {
    let mut s = a.scenario.load()?;
    if a.episodes == 0 || a.horizon == 0 {
        anyhow::bail!("--episodes and --horizon must be at least 1");
    }
    s.run.policy = a.policy.clone();
    let mut policy = s.leader_policy().map_err(anyhow::Error::msg)?;
    let mut bar = Progress::new(a.episodes as u64, "episodes");
    let r = evaluate_with(&s.herding, policy.as_mut(), &EvalConfig { episodes: a.episodes, horizon: a.horizon, seed: a.seed }, |n| {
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
