//! `swarm stress`: many robots, real-time ticks, injected faults; reports figures.

use super::{CliError, RecordArgs, ScenarioArg};
use crate::rundir::RunDir;
use crate::scenario::Scenario;
use agents::policy::PolicySpec;
use clap::Args;
use std::path::PathBuf;

/// The arguments of `swarm stress`.
#[derive(Debug, Args)]
#[command(after_help = "Scheduling of the world process (any run; none of it changes what a run computes): \
SWARM_WORLD_CPU=N|none pins the world to CPU N or to none (default: the first it may use); \
SWARM_WORLD_FIFO=0 keeps its wake-up of the robots at the normal priority (default: SCHED_FIFO 1 when permitted). \
RUN/logs/world.log says what it did.")]
pub struct StressArgs {
    /// The scenario.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// Leaders (each its own process).
    #[arg(long)]
    leaders: Option<usize>,
    /// Followers (each its own process).
    #[arg(long)]
    followers: Option<usize>,
    /// Ticks to run (one episode of this length).
    #[arg(long, default_value_t = 200)]
    ticks: usize,
    /// Real-time mode at this tick rate (Hz); lock-step when omitted.
    #[arg(long)]
    rate: Option<f64>,
    /// Kill a process at a tick: ROLE:ID@TICK, e.g. robot:3@100 (repeatable). Robots restart on failure.
    #[arg(long, value_name = "ROLE:ID@TICK")]
    kill: Vec<String>,
    /// Random robot kills per second.
    #[arg(long, default_value_t = 0.0)]
    kill_rate: f64,
    /// Lock-step deadline per tick, ms.
    #[arg(long, default_value_t = 1000)]
    deadline_ms: u64,
    /// What leaders see: full or delta.
    #[arg(long, value_parser = ["full", "delta"])]
    visibility: Option<String>,
    /// Run folder (default runs/<name>-<time>-<tag>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    record: RecordArgs,
}

/// The figures `swarm stress` reports (and writes as `stress-report.json`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StressReport {
    /// Child processes (world + robots).
    pub processes: usize,
    /// Ticks stepped.
    pub ticks: u64,
    /// Tick latency, publish to last command.
    pub tick_p50_us: f64,
    /// 99th percentile.
    pub tick_p99_us: f64,
    /// Largest.
    pub tick_max_us: f64,
    /// Commands that missed their tick.
    pub deadline_misses: u64,
    /// Processes restarted.
    pub restarts: u64,
    /// Commands refused (non-finite, unknown robot, wrong tick, duplicates).
    pub rejected_commands: u64,
    /// Transitions sent by leaders (training only; 0 here).
    pub transitions_sent: u64,
    /// Transitions received by the learner (training only; 0 here).
    pub transitions_received: u64,
    /// Mean RSS per robot process, MiB.
    pub rss_mib: f64,
    /// Mean PSS per robot process, MiB.
    pub pss_mib: f64,
    /// Robot-steps per second over the ticks (robots x ticks / time in ticks).
    pub robot_steps_per_s: f64,
    /// The run's status.
    pub status: String,
}

/// Builds the stress scenario of `a` on top of the scenario file (or the paper's).
pub fn stress_scenario(a: &StressArgs) -> Result<Scenario, CliError> {
    let mut s = a.scenario.load()?;
    s.name = "stress".into();
    if let Some(l) = a.leaders {
        s.herding.leaders = l;
    }
    if let Some(f) = a.followers {
        s.herding.followers = f;
    }
    s.herding.horizon = a.ticks.max(1);
    s.run.episodes = 1;
    s.run.tick_deadline_ms = a.deadline_ms;
    if matches!(s.run.policy, PolicySpec::QFile(_)) && (a.leaders.is_some() || a.followers.is_some()) {
        s.run.policy = PolicySpec::Drive;
    }
    if let Some(rate) = a.rate {
        s.run.mode = crate::scenario::Mode::RealTime;
        s.run.rate_hz = rate;
    }
    if let Some(v) = &a.visibility {
        s.run.visibility = if v == "delta" { crate::scenario::Visibility::Delta } else { crate::scenario::Visibility::Full };
    }
    for k in &a.kill {
        s.faults.push(crate::scenario::Fault::parse_kill(k).map_err(anyhow::Error::msg)?);
    }
    s.run.kill_rate_hz = a.kill_rate;
    if (!a.kill.is_empty() || a.kill_rate > 0.0) && s.restart.robot.policy == crate::scenario::RestartKind::Never {
        s.restart.robot.policy = crate::scenario::RestartKind::OnFailure;
        s.restart.robot.max = 1000;
    }
    // discs covering more than a third of the arena cannot all move: make them points
    let robots = (s.herding.leaders + s.herding.followers) as f64;
    let cover = robots * std::f64::consts::PI * s.herding.robot_radius.powi(2) / (s.herding.width * s.herding.height);
    if s.run.collisions && cover > 0.33 {
        eprintln!(
            "swarm: {robots} discs would cover {:.0} % of the arena: collisions off (points, one rapier step a tick) for this stress run",
            cover * 100.0
        );
        s.run.collisions = false;
        // points at constant velocity through a tick: rapier's substeps would compute the same
        // motion ten times (a millisecond of the world's serial time per tick at 1000 robots)
        s.run.substeps = 1;
    }
    s.validate()?;
    Ok(s)
}

/// `swarm stress`.
pub fn stress(a: StressArgs) -> Result<(), CliError> {
    let mut s = stress_scenario(&a)?;
    let record = a.record.apply(&mut s);
    let robots = s.herding.leaders + s.herding.followers;
    let exe = super::current_exe()?;
    let mut bar = crate::progress::Progress::new(s.herding.horizon as u64, "ticks");
    let launch = crate::supervisor::Launch {
        scenario: s,
        out: a.out,
        exe,
        startup_timeout: std::time::Duration::from_secs(300),
        resume: None,
        on_progress: None,
        on_tick: Some(Box::new(move |t: u64| bar.update(t, ""))),
        record,
        command: "stress".into(),
    };
    let (summary, failed) = match crate::supervisor::run(launch).map_err(Box::new) {
        Ok(sm) => (sm, None),
        Err(mut e) => match e.summary.take() {
            // the run failed after it started: its figures still count
            Some(sm) => (*sm, Some(e)),
            None => return Err(e.into()),
        },
    };
    let busy_s = summary.tick_total_us.p50 * summary.ticks as f64 / 1e6;
    let r = StressReport {
        processes: summary.processes.iter().filter(|p| p.exit != "replaced").count(),
        ticks: summary.ticks,
        tick_p50_us: summary.tick_latency_us.p50,
        tick_p99_us: summary.tick_latency_us.p99,
        tick_max_us: summary.tick_latency_us.max,
        deadline_misses: summary.deadline_misses,
        restarts: summary.restarts,
        rejected_commands: summary.rejected_commands,
        transitions_sent: summary.transitions_sent,
        transitions_received: summary.transitions_received,
        rss_mib: summary.rss_mib.unwrap_or(0.0),
        pss_mib: summary.pss_mib.unwrap_or(0.0),
        robot_steps_per_s: if busy_s > 0.0 { (robots as u64 * summary.ticks) as f64 / busy_s } else { 0.0 },
        status: summary.status.clone(),
    };
    RunDir::write_json(&RunDir::new(&summary.run_dir).stress_report(), &r)?;
    if a.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        println!("run folder          {}", summary.run_dir.display());
        println!("status              {}", r.status);
        println!("processes           {} (1 world + {robots} robots, restarts {})", r.processes, r.restarts);
        println!("ticks               {}", r.ticks);
        println!("tick latency        p50 {:.0} us, p99 {:.0} us, max {:.0} us", r.tick_p50_us, r.tick_p99_us, r.tick_max_us);
        println!("deadline misses     {}", r.deadline_misses);
        println!("rejected commands   {}", r.rejected_commands);
        println!("memory per robot    RSS {:.2} MiB, PSS {:.2} MiB", r.rss_mib, r.pss_mib);
        println!("robot-steps/s       {:.0}", r.robot_steps_per_s);
    }
    match failed {
        None => Ok(()),
        Some(e) => Err((*e).into()),
    }
}
