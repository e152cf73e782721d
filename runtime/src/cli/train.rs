//! `swarm train`: train the leaders' Q-function, through the processes or in process.

use super::print::{print_recording, print_report};
use super::{override_common, CliError, EngineArg, RecordArgs, ScenarioArg};
use crate::msg::LearnerProgress;
use crate::progress::Progress;
use crate::scenario::Scenario;
use crate::supervisor::{Launch, RecordOptions};
use agents::eval::{evaluate, EvalConfig};
use agents::policy::Greedy;
use anyhow::anyhow;
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;

/// The arguments of `swarm train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// Train in this process, without robot or learner processes.
    #[arg(long)]
    in_process: bool,
    /// Training episodes, all arenas together (default: the scenario's, 4000).
    #[arg(long)]
    episodes: Option<usize>,
    /// Arenas run side by side per round (default: the scenario's `train.arenas`, 4).
    #[arg(long)]
    arenas: Option<usize>,
    /// Seed of every random choice (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Continue the training run whose learner checkpoint this is (through processes).
    #[arg(long, value_name = "CKPT")]
    resume: Option<PathBuf>,
    /// The world's integrator: `ideal` (the paper's point masses; equals in-process training
    /// bit for bit) or `rapier` (discs, collisions).
    #[arg(long, value_enum, default_value = "ideal")]
    engine: EngineArg,
    /// Run folder (through processes; default runs/<name>-<time>-<tag>, the Q-network is
    /// DIR/qnet.json) or, with --in-process, the Q-network file (default qnet.json; a path not
    /// ending in .json is taken as a folder).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip the evaluation of the trained network at the end.
    #[arg(long)]
    no_eval: bool,
    #[command(flatten)]
    record: RecordArgs,
}

/// `swarm train`.
pub fn train(a: TrainArgs) -> Result<(), CliError> {
    let mut s = a.scenario.load()?;
    // a training run plays the training's arenas; --arenas sets both
    s.run.arenas = a.arenas.unwrap_or(s.train.arenas);
    s.train.arenas = s.run.arenas;
    override_common(&mut s, None, a.seed);
    if let Some(e) = a.episodes {
        s.train.episodes = e;
    }
    s.run.training = true;
    s.run.engine = a.engine.into();
    if s.run.trace_every == 1 {
        // a training run traces every 100th episode unless the scenario asks otherwise
        s.run.trace_every = 100;
    }
    if s.run.record_every == 1 {
        // and records the trajectories of every 100th
        s.run.record_every = 100;
    }
    let record = a.record.apply(&mut s);
    // lock-step training waits for the learner at every round: a fit is never a missed deadline
    s.run.tick_deadline_ms = s.run.tick_deadline_ms.max(600_000);
    s.validate()?;
    let qnet = if a.in_process {
        if a.resume.is_some() {
            anyhow::bail!("--resume continues a training run through processes; drop --in-process");
        }
        in_process(&s, a.out)?
    } else {
        through_processes(&s, a.out, a.resume, record)?
    };
    if !a.no_eval {
        let model = agents::nets::QModel::load(&qnet)?;
        let mut policy = Greedy::new(model, s.herding.clone(), qnet.display().to_string()).map_err(anyhow::Error::msg)?;
        let r = evaluate(&s.herding, &mut policy, &EvalConfig { episodes: 1000, horizon: s.herding.horizon, seed: 0 });
        println!();
        print_report(&format!("greedy on {} (swarm eval --policy {})", qnet.display(), qnet.display()), &r);
    }
    Ok(())
}

/// Trains in this process; the Q-network is `out` (a `.json` file, or `qnet.json` in the
/// folder `out`; `qnet.json` by default).
fn in_process(s: &Scenario, out: Option<PathBuf>) -> Result<PathBuf, CliError> {
    let out = out.unwrap_or_else(|| PathBuf::from("qnet.json"));
    let out = if out.extension().is_some_and(|e| e == "json") { out } else { out.join("qnet.json") };
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| anyhow!("cannot create {}: {e}", d.display()))?;
    }
    let total = s.train.episodes as u64;
    let mut bar = Progress::new(total, "episodes");
    let started = Instant::now();
    let mut recent = std::collections::VecDeque::new();
    let learner = agents::learn::train_in_process(&s.herding, &s.train, s.seed, s.run.arenas, |fit| {
        recent.push_back(fit.episode_return);
        if recent.len() > 100 {
            recent.pop_front();
        }
        let mean = recent.iter().sum::<f64>() / recent.len() as f64;
        bar.update(fit.version, &format!("return(100) {mean:+.4} loss {:.2e}", fit.loss));
    });
    learner.model().save(&out)?;
    println!("trained {total} episodes in process in {:.2} s (seed {}, {} arenas)", started.elapsed().as_secs_f64(), s.seed, s.run.arenas);
    println!("Q-network         {}", out.display());
    Ok(out)
}

/// Trains through the processes (a world, a process per robot, the learner); the Q-network
/// the learner wrote.
fn through_processes(s: &Scenario, out: Option<PathBuf>, resume: Option<PathBuf>, record: RecordOptions) -> Result<PathBuf, CliError> {
    let mut bar = Progress::new(s.train.episodes as u64, "episodes");
    let started = Instant::now();
    let on_progress = Box::new(move |p: &LearnerProgress| {
        let rate = p.transitions as f64 / started.elapsed().as_secs_f64().max(1e-9);
        bar.update(p.episodes, &format!("{rate:.0} transitions/s, return(100) {:+.4} loss {:.2e}", p.mean_return, p.loss));
    });
    let launch = Launch {
        scenario: s.clone(),
        out,
        exe: super::current_exe()?,
        startup_timeout: std::time::Duration::from_secs(60),
        resume,
        on_progress: Some(on_progress),
        on_tick: None,
        record,
        command: "train".into(),
    };
    let summary = crate::supervisor::run(launch)?;
    println!(
        "trained {} episodes through {} processes in {:.2} s (seed {}, {} arenas)",
        summary.episodes_fitted,
        summary.processes.len(),
        summary.wall_s,
        s.seed,
        s.run.arenas
    );
    println!("run folder        {}", summary.run_dir.display());
    println!("transitions       {} sent, {} received", summary.transitions_sent, summary.transitions_received);
    print_recording(&summary);
    if let Some(c) = &summary.checkpoint {
        println!("checkpoint        {}", c.display());
    }
    summary.qnet.clone().ok_or_else(|| anyhow!("the learner wrote no Q-network"))
}
