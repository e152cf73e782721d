//! `swarm train`: train the leaders' Q-function, through the processes or in process.

use super::flags;
use super::print::{print_recording, print_report};
use super::{CliError, RecordArgs, ScenarioArg};
use crate::msg::LearnerProgress;
use crate::progress::Progress;
use crate::rundir::{ProgressLog, ProgressRow, Summary};
use crate::scenario::Scenario;
use crate::supervisor::{Launch, RecordOptions};
use agents::eval::{evaluate_with, EvalConfig, EvalReport};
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
    /// Training episodes, all arenas together (default: the scenario's train.episodes, 4000).
    #[arg(long, value_parser = flags::field::<usize>("train.episodes"))]
    episodes: Option<usize>,
    /// Arenas run side by side per round (default: the scenario's train.arenas, 4).
    #[arg(long, value_parser = flags::field::<usize>("train.arenas"))]
    arenas: Option<usize>,
    /// Seed of every random choice (default: the scenario's).
    #[arg(long, value_parser = flags::field::<u64>("seed"))]
    seed: Option<u64>,
    /// Continue the training run whose learner checkpoint this is (through processes).
    #[arg(long, value_name = "CKPT")]
    resume: Option<PathBuf>,
    /// Start from the network of this Q-file instead of random weights (fine-tuning; default:
    /// the scenario's train.init, none).
    #[arg(long, value_name = "Q.json")]
    init: Option<PathBuf>,
    /// The world the episodes are played and validated in.
    #[command(flatten)]
    world: super::world::WorldArgs,
    /// Run folder (through processes; default runs/<name>-<time>-<tag>, the Q-network is
    /// DIR/qnet.json) or, with --in-process, the Q-network file (default qnet.json; a path not
    /// ending in .json is taken as a folder, which gets progress.csv too).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Skip the evaluation of the trained network at the end.
    #[arg(long)]
    no_eval: bool,
    /// Print the run's summary (and the evaluation) as one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    record: RecordArgs,
}

/// What `swarm train --json` prints: the training, the run's summary and the evaluation.
#[derive(Debug, serde::Serialize)]
pub struct TrainSummary {
    /// `processes` (a world, a process per robot, the learner) or `in-process`.
    pub through: &'static str,
    /// Episodes trained, all arenas together.
    pub episodes: u64,
    /// The seed.
    pub seed: u64,
    /// Arenas per round.
    pub arenas: usize,
    /// Wall time of the training, seconds.
    pub wall_s: f64,
    /// The trained Q-network.
    pub qnet: PathBuf,
    /// The learning curve, `progress.csv` (none for an in-process training to a `.json` file).
    pub curve: Option<PathBuf>,
    /// The supervisor's summary (summary.json; through processes only).
    pub run: Option<Summary>,
    /// The greedy evaluation of the network (none with --no-eval).
    pub eval: Option<EvalReport>,
}

/// The scenario of `swarm train` with `a`'s flags applied, validated.
pub fn train_scenario(a: &TrainArgs) -> Result<(Scenario, RecordOptions), CliError> {
    let mut b = a.scenario.read()?;
    b.set("arenas", "train.arenas", a.arenas, |s, v| s.train.arenas = v);
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    b.set("episodes", "train.episodes", a.episodes, |s, e| s.train.episodes = e);
    b.set("init", "train.init", a.init.as_ref().map(|p| p.display().to_string()), |s, p| s.train.init = Some(p));
    // the world of a training is the scenario's train_engine unless --engine says otherwise
    let e = b.scenario().run.train_engine;
    b.scenario().run.engine = e;
    a.world.apply(&mut b);
    let s = b.scenario();
    // a training run plays the training's arenas
    s.run.arenas = s.train.arenas;
    s.run.training = true;
    if s.run.trace_every == 1 {
        // a training run traces every 100th episode unless the scenario asks otherwise
        s.run.trace_every = 100;
    }
    if s.run.record_every == 1 {
        // and records the trajectories of every 100th
        s.run.record_every = 100;
    }
    let record = a.record.apply(s);
    // lock-step training waits for the learner at every round: a fit is never a missed deadline
    s.run.tick_deadline_ms = s.run.tick_deadline_ms.max(600_000);
    let mut s = b.check()?;
    if let Some(init) = s.train.init.clone() {
        // a network that cannot start this training is refused before any process starts; the
        // learner process reads it from wherever it runs
        let full = std::fs::canonicalize(&init).map_err(|e| anyhow!("--init {init}: {e}"))?;
        s.train.init = Some(full.display().to_string());
        crate::learner::initial(&s).map_err(|e| anyhow!("--init {init}: {e}"))?;
    }
    Ok((s, record))
}

/// `swarm train`.
pub fn train(a: TrainArgs) -> Result<(), CliError> {
    let (s, record) = train_scenario(&a)?;
    let mut done = if a.in_process {
        if a.resume.is_some() {
            anyhow::bail!("--resume continues a training run through processes; drop --in-process");
        }
        in_process(&s, a.out)?
    } else {
        through_processes(&s, a.out, a.resume, record)?
    };
    if !a.json {
        print_training(&done);
    }
    if !a.no_eval {
        let model = agents::nets::QModel::load(&done.qnet)?;
        let name = done.qnet.display().to_string();
        let mut policy = Greedy::new(model, s.herding.clone(), name.clone()).map_err(anyhow::Error::msg)?;
        // the held-out protocol in the world it was trained in, at the substeps the robots run at
        let config = EvalConfig { episodes: 1000, horizon: s.herding.horizon, seed: 0 };
        let r = evaluate_with(&s.herding, &mut policy, &config, &s.run_worlds(), |_, _| {});
        if !a.json {
            println!();
            print_report(&format!("greedy on {name} (swarm eval --policy {name})"), &r);
        }
        done.eval = Some(r);
    }
    if a.json {
        println!("{}", serde_json::to_string(&done)?);
    }
    Ok(())
}

/// Prints what a training did, for a person.
fn print_training(t: &TrainSummary) {
    let how = match &t.run {
        Some(sm) => format!("through {} processes", sm.processes.len()),
        None => "in process".into(),
    };
    println!("trained {} episodes {how} in {:.2} s (seed {}, {} arenas)", t.episodes, t.wall_s, t.seed, t.arenas);
    if let Some(c) = &t.curve {
        println!("learning curve    {} (swarm plot {})", c.display(), c.parent().unwrap_or(c).display());
    }
    match &t.run {
        None => println!("Q-network         {}", t.qnet.display()),
        Some(sm) => {
            println!("run folder        {}", sm.run_dir.display());
            println!("transitions       {} sent, {} received", sm.transitions_sent, sm.transitions_received);
            print_recording(sm);
            if let Some(c) = &sm.checkpoint {
                println!("checkpoint        {}", c.display());
            }
        }
    }
}

/// Trains in this process; the Q-network is `out` (a `.json` file, or `qnet.json` in the
/// folder `out`; `qnet.json` by default).
fn in_process(s: &Scenario, out: Option<PathBuf>) -> Result<TrainSummary, CliError> {
    let out = out.unwrap_or_else(|| PathBuf::from("qnet.json"));
    // a folder gets the learning curve beside the network, as a run folder does
    let curve_in = out.extension().is_none_or(|e| e != "json").then(|| crate::rundir::RunDir::new(&out));
    let out = if curve_in.is_none() { out } else { out.join("qnet.json") };
    if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(|e| anyhow!("cannot create {}: {e}", d.display()))?;
    }
    let total = s.train.episodes as u64;
    let mut bar = Progress::new(total, "episodes");
    let started = Instant::now();
    let mut recent = std::collections::VecDeque::new();
    let mut curve = curve_in.map(|d| ProgressLog::open(&d.progress(), 0)).transpose()?;
    let mut failed = None;
    let learner = crate::learner::fresh(s).map_err(anyhow::Error::from)?;
    let learner = agents::learn::continue_in_process(learner, total, s.seed, s.run.arenas, |fit| {
        if let Some(c) = curve.as_mut().filter(|_| failed.is_none()) {
            failed = c.push(&ProgressRow::of(fit, started.elapsed().as_secs_f64())).err();
        }
        recent.push_back(fit.episode_return);
        if recent.len() > 100 {
            recent.pop_front();
        }
        let mean = recent.iter().sum::<f64>() / recent.len() as f64;
        bar.update(fit.version, &format!("return(100) {mean:+.4} loss {:.2e}", fit.loss));
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    learner.model().save(&out)?;
    let wall_s = started.elapsed().as_secs_f64();
    let curve = curve.map(|c| c.path().to_path_buf());
    Ok(TrainSummary {
        through: "in-process",
        episodes: total,
        seed: s.seed,
        arenas: s.run.arenas,
        wall_s,
        qnet: out,
        curve,
        run: None,
        eval: None,
    })
}

/// Trains through the processes (a world, a process per robot, the learner).
fn through_processes(s: &Scenario, out: Option<PathBuf>, resume: Option<PathBuf>, record: RecordOptions) -> Result<TrainSummary, CliError> {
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
    let qnet = summary.qnet.clone().ok_or_else(|| anyhow!("the learner wrote no Q-network (run folder {})", summary.run_dir.display()))?;
    let curve = Some(crate::rundir::RunDir::new(&summary.run_dir).progress()).filter(|c| c.exists());
    Ok(TrainSummary {
        through: "processes",
        episodes: summary.episodes_fitted,
        seed: s.seed,
        arenas: s.run.arenas,
        wall_s: summary.wall_s,
        qnet,
        curve,
        run: Some(summary),
        eval: None,
    })
}
