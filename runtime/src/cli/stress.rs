//! `swarm stress`: many robots, real-time ticks, injected faults; reports figures.

use super::flags;
use super::{CliError, EngineArg, RecordArgs, ScenarioArg};
use crate::rundir::RunDir;
use crate::scenario::{Fault, Mode, RestartKind, Scenario, Visibility};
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
    /// Leaders, each its own process (default: the scenario's).
    #[arg(long, value_parser = flags::field::<usize>("herding.leaders"))]
    leaders: Option<usize>,
    /// Followers, each its own process (default: the scenario's).
    #[arg(long, value_parser = flags::field::<usize>("herding.followers"))]
    followers: Option<usize>,
    /// Ticks to run: one episode of this length (default: the scenario's herding.horizon).
    #[arg(long, value_parser = flags::field::<usize>("herding.horizon"))]
    ticks: Option<usize>,
    #[arg(long, help = super::policy_help(POLICY), long_help = super::policy_long_help(POLICY))]
    policy: Option<PolicySpec>,
    /// Seed (default: the scenario's).
    #[arg(long, value_parser = flags::field::<u64>("seed"))]
    seed: Option<u64>,
    /// Arenas served by the same processes each tick (default: the scenario's run.arenas).
    #[arg(long, value_parser = flags::field::<usize>("run.arenas"))]
    arenas: Option<usize>,
    /// The world's integrator (default: the scenario's run.engine).
    #[arg(long, value_enum)]
    engine: Option<EngineArg>,
    /// Real-time mode at this tick rate (Hz); the scenario's mode when omitted (lock-step by default).
    #[arg(long, allow_negative_numbers = true, value_parser = flags::field::<f64>("run.rate_hz"))]
    rate: Option<f64>,
    /// Kill a process at a tick: ROLE:ID@TICK, e.g. robot:3@100 (repeatable). Robots restart on failure.
    #[arg(long, value_name = "ROLE:ID@TICK")]
    kill: Vec<String>,
    /// Random robot kills per second (default: the scenario's run.kill_rate_hz, 0). Robots restart on failure.
    #[arg(long, allow_negative_numbers = true, value_parser = flags::field::<f64>("run.kill_rate_hz"))]
    kill_rate: Option<f64>,
    /// Lock-step deadline per tick, ms (default: the scenario's run.tick_deadline_ms).
    #[arg(long, value_parser = flags::field::<u64>("run.tick_deadline_ms"))]
    deadline_ms: Option<u64>,
    /// What leaders see: full or delta (default: the scenario's run.visibility).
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

const POLICY: &str = "The leaders' policy (default: the scenario's run.policy; drive when --leaders or --followers resize a scenario whose policy is a Q-network)";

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

/// Builds the stress scenario of `a` on top of the scenario file (or the embedded default):
/// the flags applied, then validated once.
pub fn stress_scenario(a: &StressArgs) -> Result<Scenario, CliError> {
    let mut b = a.scenario.read()?;
    b.scenario().name = "stress".into();
    b.set("leaders", "herding.leaders", a.leaders, |s, v| s.herding.leaders = v);
    b.set("followers", "herding.followers", a.followers, |s, v| s.herding.followers = v);
    b.set("ticks", "herding.horizon", a.ticks, |s, v| s.herding.horizon = v);
    b.scenario().run.episodes = 1;
    if matches!(b.scenario().run.policy, PolicySpec::QFile(_) | PolicySpec::Lookahead { .. })
        && (a.leaders.is_some() || a.followers.is_some())
    {
        // a Q-network is trained for its scenario's numbers of robots
        b.scenario().run.policy = PolicySpec::Drive;
    }
    b.set("policy", "run.policy", a.policy.clone(), |s, p| s.run.policy = p);
    b.set("seed", "seed", a.seed, |s, v| s.seed = v);
    b.set("arenas", "run.arenas", a.arenas, |s, v| s.run.arenas = v);
    b.set("engine", "run.engine", a.engine, |s, e| s.run.engine = e.into());
    b.set("deadline-ms", "run.tick_deadline_ms", a.deadline_ms, |s, v| s.run.tick_deadline_ms = v);
    b.set("rate", "run.rate_hz", a.rate, |s, rate| {
        s.run.mode = Mode::RealTime;
        s.run.rate_hz = rate;
    });
    b.set("visibility", "run.visibility", a.visibility.as_deref(), |s, v| {
        s.run.visibility = if v == "delta" { Visibility::Delta } else { Visibility::Full }
    });
    for k in &a.kill {
        let fault = Fault::parse_kill(k).map_err(anyhow::Error::msg)?;
        b.given(format!("--kill {k}"), "faults");
        b.scenario().faults.push(fault);
    }
    b.set("kill-rate", "run.kill_rate_hz", a.kill_rate, |s, v| s.run.kill_rate_hz = v);
    let restart = &mut b.scenario().restart.robot;
    if (!a.kill.is_empty() || a.kill_rate.is_some_and(|r| r > 0.0)) && restart.policy == RestartKind::Never {
        restart.policy = RestartKind::OnFailure;
        restart.max = 1000;
    }
    let mut s = b.check()?;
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
