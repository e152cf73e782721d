//! `swarm export robotarium`: a learned leader as a Robotarium experiment (the `robotarium`
//! crate's export): `main.py`, `starts.json` (held-out starts) and a README in a folder.

use super::flags;
use super::{CliError, ScenarioArg};
use crate::scenario::Visibility;
use agents::nets::{QFunction, QModel};
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// The arguments of `swarm export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    #[command(subcommand)]
    target: Target,
}

#[derive(Debug, Subcommand)]
enum Target {
    /// A Robotarium experiment: `main.py` (rps and numpy only, the network embedded), the
    /// held-out starts as `starts.json`, a README on how to submit it.
    Robotarium(RobotariumArgs),
}

/// The arguments of `swarm export robotarium`.
#[derive(Debug, Args)]
pub struct RobotariumArgs {
    /// The scenario (its arena, robots, anchor, delta, horizon).
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// The leaders' Q-network: a set network (`network = "sets"`; every leader decides on the
    /// whole state) or a team network in a scenario with `visibility = "delta"` (each leader on
    /// its own view).
    #[arg(long, value_name = "Q.json")]
    policy: PathBuf,
    /// The folder written.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Held-out starts written to starts.json (episodes 0.. of the evaluation stream).
    #[arg(long, default_value_t = 50, value_parser = flags::at_least_one::<usize>)]
    starts: usize,
    /// Model steps of each episode (default: the scenario's herding.horizon).
    #[arg(long, value_parser = flags::field::<usize>("herding.horizon"))]
    horizon: Option<usize>,
    /// Seed of the evaluation stream (default: the scenario's).
    #[arg(long, value_parser = flags::field::<u64>("seed"))]
    seed: Option<u64>,
}

/// `swarm export`.
pub fn export(a: ExportArgs) -> Result<(), CliError> {
    match a.target {
        Target::Robotarium(a) => robotarium(a),
    }
}

fn robotarium(a: RobotariumArgs) -> Result<(), CliError> {
    let mut b = a.scenario.read()?;
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    b.set("horizon", "herding.horizon", a.horizon, |s, v| s.herding.horizon = v);
    let s = b.check()?;
    let p = &s.herding;
    let model = QModel::load(&a.policy)?;
    model.check_layout(p).map_err(anyhow::Error::msg)?;
    // the script runs a set network on the whole state, a team network on each leader's view:
    // what the swarm's leaders do with them under the scenario's visibility
    let delta = s.run.visibility == Visibility::Delta;
    match (&model.net, delta) {
        (QFunction::Sets(_), false) | (QFunction::Team(_), true) => {}
        (net, _) => anyhow::bail!(
            "{}: a network of kind {:?} with visibility = {:?}; the Robotarium script runs a set network with full visibility or a team network with visibility = \"delta\"",
            a.policy.display(),
            net.layout().network,
            if delta { "delta" } else { "full" }
        ),
    }
    let held_out = (0..a.starts as u64).map(|e| agents::eval::eval_start(p, s.seed, e)).collect();
    let e =
        robotarium::export::Experiment { net: &model.net, p, cfg: s.unicycle(), start: agents::eval::eval_start(p, s.seed, 0), held_out };
    for path in robotarium::export::write(&a.out, &e)? {
        println!("wrote {}", path.display());
    }
    println!("run it: python3 {}/main.py --starts {}/starts.json", a.out.display(), a.out.display());
    Ok(())
}
