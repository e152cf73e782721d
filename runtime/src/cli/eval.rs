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
    #[command(flatten)]
    world: super::world::WorldArgs,
    /// Also write one JSON line per episode to FILE: its index, J(0), J(T), chi(T), success
    /// and first tick of success (the fields `swarm run` writes to world-stats.json).
    #[arg(long, value_name = "FILE")]
    episodes_out: Option<std::path::PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

const POLICY: &str = "The policy evaluated";

/// The scenario of `swarm eval` with `a`'s flags applied, validated.
pub fn eval_scenario(a: &EvalArgs) -> Result<crate::scenario::Scenario, CliError> {
    let mut b = a.scenario.read()?;
    b.set("policy", "run.policy", Some(a.policy.clone()), |s, p| s.run.policy = p);
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    a.world.apply(&mut b);
    b.check()
}

/// `swarm eval`.
pub fn eval(a: EvalArgs) -> Result<(), CliError> {
    let s = eval_scenario(&a)?;
    let mut policy = s.leader_policy().map_err(anyhow::Error::msg)?;
    let mut bar = Progress::new(a.episodes as u64, "episodes");
    let config = EvalConfig { episodes: a.episodes, horizon: a.horizon.unwrap_or(s.herding.horizon), seed: s.seed };
    let mut lines = a.episodes_out.as_ref().map(|path| EpisodeLines::create(path)).transpose()?;
    let r = evaluate_with(&s.herding, policy.as_mut(), &config, &s.worlds(), |e, o| {
        let n = e + 1;
        if let Some(l) = lines.as_mut() {
            l.push(e as u64, o);
        }
        if !a.json && (n % 10 == 0 || n == a.episodes) {
            bar.update(n as u64, "");
        }
    });
    if let Some(l) = lines {
        l.finish()?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print_report(&a.policy.to_string(), &r);
    }
    Ok(())
}

/// The per-episode file of `swarm eval --episodes-out`, a JSON line per episode; the first
/// write error is kept and reported at the end.
struct EpisodeLines {
    path: std::path::PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    failed: Option<std::io::Error>,
}

/// One line of it.
#[derive(serde::Serialize)]
struct EpisodeLine {
    episode: u64,
    j0: f64,
    j_end: f64,
    chi: f64,
    success: bool,
    first_success: Option<usize>,
}

impl EpisodeLines {
    fn create(path: &std::path::Path) -> Result<Self, CliError> {
        let file = std::fs::File::create(path).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", path.display()))?;
        Ok(Self { path: path.to_path_buf(), out: std::io::BufWriter::new(file), failed: None })
    }

    fn push(&mut self, episode: u64, o: &agents::eval::EpisodeOutcome) {
        use std::io::Write;
        if self.failed.is_some() {
            return;
        }
        let line =
            EpisodeLine { episode, j0: o.j0, j_end: o.j_end, chi: o.chi_end, success: o.chi_end == 1.0, first_success: o.first_success };
        let text = serde_json::to_string(&line).unwrap_or_default();
        self.failed = writeln!(self.out, "{text}").err();
    }

    fn finish(mut self) -> Result<(), CliError> {
        use std::io::Write;
        match self.failed.take().map_or_else(|| self.out.flush(), Err) {
            Ok(()) => Ok(()),
            Err(e) => Err(anyhow::anyhow!("cannot write {}: {e}", self.path.display())),
        }
    }
}
