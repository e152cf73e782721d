//! `swarm rollout`: one episode in process, a JSON line per tick.

use super::flags;
use super::{CliError, ScenarioArg};
use crate::rundir::TraceLine;
use crate::scenario::Scenario;
use agents::model::{self, ArenaState, Rng, Stream};
use agents::policy::PolicySpec;
use clap::Args;
use std::io::Write;

/// The arguments of `swarm rollout`.
#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    #[arg(long, help = super::policy_help(POLICY), long_help = super::policy_long_help(POLICY))]
    policy: PolicySpec,
    /// Seed: the episode starts from evaluation start `episode` of this stream (default: the
    /// scenario's, as `swarm run` plays it).
    #[arg(long, value_parser = flags::field::<u64>("seed"))]
    seed: Option<u64>,
    /// Which episode of the stream.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Ticks (default: the scenario's herding.horizon).
    #[arg(long, value_parser = flags::field::<usize>("herding.horizon"))]
    horizon: Option<usize>,
    #[command(flatten)]
    world: super::world::WorldArgs,
}

const POLICY: &str = "The leaders' policy";

/// Runs one in-process episode in the scenario's world and returns its trace (the reference
/// that runs are checked against).
pub fn rollout_trace(s: &Scenario, spec: &PolicySpec, seed: u64, episode: u64, horizon: usize) -> Result<Vec<TraceLine>, CliError> {
    let p = &s.herding;
    let mut s = s.clone();
    s.run.policy = spec.clone();
    let mut policy = s.leader_policy().map_err(anyhow::Error::msg)?;
    let mut world = s.worlds().make(p);
    world.reset(&agents::eval::eval_start(p, seed, episode));
    // the episode's own anchor when the scenario draws one per episode
    let pe = agents::eval::eval_world(p, seed, episode);
    policy.set_anchor(pe.anchor);
    let mut state: ArenaState = world.state();
    // one random stream per leader, as every leader process has its own
    let mut rngs: Vec<Rng> = (0..p.leaders).map(|i| Rng::derive(Stream::Policy, seed, episode, i as u64)).collect();
    let mut out = vec![];
    for tick in 0..horizon {
        let actions: Vec<usize> = (0..p.leaders).map(|i| policy.heading(&state, i, &mut rngs[i])).collect();
        let headings = world.headings();
        world.step_headings(&actions, p);
        let next = world.state();
        let reward = model::reward(&state, &next, &pe);
        let actions = actions.iter().map(|&k| k as i64).collect();
        out.push(TraceLine {
            arena: None,
            episode,
            tick,
            leaders: state.leaders.clone(),
            followers: state.followers.clone(),
            actions,
            reward,
            headings,
            anchor: p.goal_conditioned().then_some(pe.anchor),
        });
        state = next;
    }
    Ok(out)
}

/// The scenario of `swarm rollout` with `a`'s flags applied, validated.
pub fn rollout_scenario(a: &RolloutArgs) -> Result<Scenario, CliError> {
    let mut b = a.scenario.read()?;
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    a.world.apply(&mut b);
    b.check()
}

/// `swarm rollout`.
pub fn rollout(a: RolloutArgs) -> Result<(), CliError> {
    let s = rollout_scenario(&a)?;
    let trace = rollout_trace(&s, &a.policy, s.seed, a.episode, a.horizon.unwrap_or(s.herding.horizon))?;
    let mut out = std::io::stdout().lock();
    for line in trace {
        let text = serde_json::to_string(&line)?;
        if writeln!(out, "{text}").is_err() {
            break; // a closed pipe (e.g. `| head`) ends the output quietly
        }
    }
    Ok(())
}
