//! The `swarm` command line: a thin layer that parses arguments and calls into the library.

use crate::scenario::Scenario;
use agents::eval::{evaluate, EvalConfig, EvalReport};
use agents::model::{self, ArenaState};
use agents::policy::PolicySpec;
use agents::rng::{Rng, Stream};
use clap::{Args, Parser, Subcommand};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::Instant;

/// swarm: a multi-process robot swarm runtime, and the herding task of Kimball & Zia.
///
/// Every robot is its own OS process; robots exchange poses over iceoryx2 shared memory, a
/// rapier2d world enforces walls and collisions, a learner process trains the leader's
/// Q-function. Without a scenario file every command uses the embedded default: the paper's
/// task (1 leader, 5 followers, 3 m x 2 m arena) with this project's learner; `swarm scenario`
/// prints it.
#[derive(Debug, Parser)]
#[command(name = "swarm", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train the leader's Q-function with the paper's protocol.
    Train(TrainArgs),
    /// Evaluate a policy with the spec's protocol (held-out starts, greedy, no exploration).
    Eval(EvalArgs),
    /// Run one episode in process and print it as JSON lines, one tick a line.
    Rollout(RolloutArgs),
    /// Print the embedded default scenario (a template for your own).
    Scenario,
    /// Launch a swarm: a world process, one process per robot, over iceoryx2.
    Run(RunArgs),
    /// Stress-test a swarm: many robots, real-time ticks, injected faults; reports figures.
    Stress(StressArgs),
    /// Measure speed: `model` (the herding core in process), `ipc` (the multi-process tick).
    Bench(BenchArgs),
    /// (internal) The world process of a run; started by the supervisor.
    #[command(hide = true)]
    World(ChildArgs),
    /// (internal) A robot process of a run; started by the supervisor.
    #[command(hide = true)]
    Robot(ChildArgs),
    /// (internal) The learner process of a training run; started by the supervisor.
    #[command(hide = true)]
    Learner(ChildArgs),
    /// (internal) The echo process of `swarm bench ipc`.
    #[command(hide = true)]
    Echo(ChildArgs),
}

#[derive(Debug, Args)]
struct RunArgs {
    /// Scenario file (TOML); the embedded default (`swarm scenario`) when omitted.
    #[arg(value_name = "SCENARIO.toml")]
    scenario: Option<PathBuf>,
    /// The leaders' policy: random, greedy, one-step, drive, plan, plan:DEPTHxHOLD or a Q-file.
    #[arg(long)]
    policy: Option<PolicySpec>,
    /// Episodes per arena (default: the scenario's).
    #[arg(long)]
    episodes: Option<usize>,
    /// Arenas B served by the same processes each tick (default: the scenario's).
    #[arg(long)]
    arenas: Option<usize>,
    /// Seed (default: the scenario's). Arena a of round r starts from evaluation start r*B + a.
    #[arg(long)]
    seed: Option<u64>,
    /// Robot discs collide (on) or are points (off); walls always hold.
    #[arg(long, value_parser = ["on", "off"])]
    collisions: Option<String>,
    /// The world's integrator (default: the scenario's, rapier).
    #[arg(long, value_enum)]
    engine: Option<EngineArg>,
    /// Run folder (default: runs/<name>-<time>-<tag>).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    record: RecordArgs,
}

/// How a run is recorded to rerun (shared by `run`, `train` and `stress`).
#[derive(Debug, Clone, Args)]
struct RecordArgs {
    /// Do not record the run (by default the `swarm-recorder` next to this binary writes
    /// RUN_DIR/recording.rrd; open it with `rerun RUN_DIR/recording.rrd`).
    #[arg(long)]
    no_record: bool,
    /// Also stream the recording to a rerun viewer started for it (the `rerun` on PATH; the
    /// file only when there is none).
    #[arg(long)]
    viewer: bool,
    /// Also stream the recording to a running viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "rerun+http://127.0.0.1:9876/proxy")]
    connect: Option<String>,
    /// Full trajectories (discs, graph, headings) for every K-th episode and the last round;
    /// metrics for every tick (default: the scenario's `record_every`; `swarm train`: 100).
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u64).range(1..))]
    record_every: Option<u64>,
    /// The recorder binary (default: swarm-recorder next to this binary).
    #[arg(long, value_name = "PATH")]
    recorder: Option<PathBuf>,
}

impl RecordArgs {
    /// Applies the options to the scenario; the supervisor's recording options.
    fn apply(&self, s: &mut Scenario) -> crate::supervisor::RecordOptions {
        if self.no_record {
            s.run.record = false;
        }
        if let Some(k) = self.record_every {
            s.run.record_every = k as usize;
        }
        crate::supervisor::RecordOptions { recorder: self.recorder.clone(), viewer: self.viewer, connect: self.connect.clone() }
    }
}

#[derive(Debug, Args)]
#[command(after_help = "Scheduling of the world process (any run; none of it changes what a run computes): \
SWARM_WORLD_CPU=N|none pins the world to CPU N or to none (default: the first it may use); \
SWARM_WORLD_FIFO=0 keeps its wake-up of the robots at the normal priority (default: SCHED_FIFO 1 when permitted). \
RUN/logs/world.log says what it did.")]
struct StressArgs {
    /// Scenario file (TOML); the embedded default (`swarm scenario`) when omitted.
    #[arg(value_name = "SCENARIO.toml")]
    scenario: Option<PathBuf>,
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
fn stress_scenario(a: &StressArgs) -> Result<Scenario, CliError> {
    let mut s = load(a.scenario.as_deref())?;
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
        s.faults.push(crate::scenario::Fault::parse_kill(k)?);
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
    s.validate().map_err(|e| e.to_string())?;
    Ok(s)
}

fn stress(a: StressArgs) -> Result<(), CliError> {
    let mut s = stress_scenario(&a)?;
    let record = a.record.apply(&mut s);
    let robots = s.herding.leaders + s.herding.followers;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the swarm binary: {e}"))?;
    let launch = crate::supervisor::Launch {
        scenario: s,
        out: a.out,
        exe,
        startup_timeout: std::time::Duration::from_secs(300),
        resume: None,
        on_progress: None,
        record,
    };
    let (summary, failed) = match crate::supervisor::run(launch) {
        Ok(sm) => (sm, None),
        Err(e) => {
            let dir = e.run_dir.clone().ok_or_else(|| e.to_string())?;
            let text = std::fs::read_to_string(dir.join("summary.json")).map_err(|_| e.to_string())?;
            (serde_json::from_str::<crate::supervisor::Summary>(&text).map_err(|_| e.to_string())?, Some(e.to_string()))
        }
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
    let text = serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?;
    agents::write_atomic(&summary.run_dir.join("stress-report.json"), text.as_bytes())
        .map_err(|e| format!("cannot write stress-report.json: {e}"))?;
    if a.json {
        println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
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
        Some(e) => Err(e),
    }
}

#[derive(Debug, Args)]
struct ChildArgs {
    /// The run folder (holds scenario.toml).
    #[arg(long)]
    run_dir: PathBuf,
    /// The run's iceoryx2 namespace tag.
    #[arg(long)]
    ns: String,
    /// The run's service prefix.
    #[arg(long)]
    prefix: String,
    /// Robot id.
    #[arg(long)]
    id: Option<usize>,
    /// How long the world waits for the robots.
    #[arg(long, default_value_t = 60_000)]
    startup_timeout_ms: u64,
    /// The world's first episode round.
    #[arg(long, default_value_t = 0)]
    start_round: u64,
    /// The learner's checkpoint to resume from.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// How many times this process was restarted.
    #[arg(long, default_value_t = 0)]
    incarnation: u32,
}

#[derive(Debug, Args)]
struct ScenarioArg {
    /// Scenario file (TOML); the embedded default (`swarm scenario`) when omitted.
    #[arg(long = "scenario", value_name = "SCENARIO.toml")]
    scenario: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// Scenario file (TOML); the embedded default (`swarm scenario`) when omitted.
    #[arg(value_name = "SCENARIO.toml")]
    scenario: Option<PathBuf>,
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

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum EngineArg {
    Ideal,
    Rapier,
}

#[derive(Debug, Args)]
struct EvalArgs {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// random, greedy (= one-step, the known-model baseline), drive, plan, plan:DEPTHxHOLD, or a Q-file path.
    #[arg(long)]
    policy: PolicySpec,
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

#[derive(Debug, Args)]
struct RolloutArgs {
    #[command(flatten)]
    scenario: ScenarioArg,
    /// random, greedy, one-step, drive, plan, plan:DEPTHxHOLD, or a Q-file path.
    #[arg(long)]
    policy: PolicySpec,
    /// Seed: the episode starts from evaluation start `episode` of this stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Which episode of the stream.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Ticks (default: the scenario's horizon).
    #[arg(long)]
    horizon: Option<usize>,
}

#[derive(Debug, Args)]
struct BenchArgs {
    /// What to measure.
    #[arg(value_enum)]
    what: BenchWhat,
    /// Training episodes for the protocol timing.
    #[arg(long, default_value_t = 4000)]
    episodes: usize,
    /// Ticks per measured configuration (ipc, record).
    #[arg(long, default_value_t = 2000)]
    ticks: usize,
    /// Runs per configuration, interleaved (record).
    #[arg(long, default_value_t = 3)]
    repeats: usize,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum BenchWhat {
    /// Model steps, Q forward/backward, and the whole paper protocol in process.
    Model,
    /// Raw iceoryx2 round trip between two processes vs the runtime's tick, B = 1 and B = 32.
    Ipc,
    /// The paper's training protocol through the processes vs in process, B = 1 and B = 32.
    Train,
    /// The recorder's cost: tick latency and training throughput with the recorder off and
    /// on, interleaved in one session (`--episodes` training episodes, default 4000).
    Record,
}

/// An error for the user: what failed, in one line.
pub type CliError = String;

/// Parses the process arguments and runs the command; returns the exit code.
pub fn main() -> i32 {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("swarm: error: {e}");
            1
        }
    }
}

fn load(path: Option<&std::path::Path>) -> Result<Scenario, CliError> {
    Scenario::load(path).map_err(|e| e.to_string())
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Train(a) => train(a),
        Command::Eval(a) => eval(a),
        Command::Rollout(a) => rollout(a),
        Command::Scenario => {
            print!("{}", crate::scenario::DEFAULT_SCENARIO);
            Ok(())
        }
        Command::Bench(a) => match a.what {
            BenchWhat::Model => crate::bench::model(a.episodes),
            BenchWhat::Ipc => crate::bench::ipc(a.ticks),
            BenchWhat::Train => crate::bench::train(a.episodes),
            BenchWhat::Record => crate::bench::record(a.ticks, a.episodes, a.repeats),
        },
        Command::Run(a) => run_swarm(a),
        Command::Stress(a) => stress(a),
        Command::World(a) => child(a, true),
        Command::Robot(a) => child(a, false),
        Command::Learner(a) => learner_child(a),
        Command::Echo(a) => {
            let ns = crate::ipc::Namespace::new(&a.ns).map_err(|e| e.to_string())?;
            crate::bench::echo(&ns, &crate::ipc::ServiceNames::new(a.prefix))
        }
    }
}

/// The options `run` and `train` share: arenas per tick and the seed.
fn override_common(s: &mut Scenario, arenas: Option<usize>, seed: Option<u64>) {
    if let Some(b) = arenas {
        s.run.arenas = b;
    }
    if let Some(seed) = seed {
        s.seed = seed;
    }
}

fn run_swarm(a: RunArgs) -> Result<(), CliError> {
    let mut s = load(a.scenario.as_deref())?;
    if let Some(p) = a.policy {
        s.run.policy = p;
    }
    override_common(&mut s, a.arenas, a.seed);
    if let Some(e) = a.episodes {
        s.run.episodes = e;
    }
    if let Some(c) = a.collisions {
        s.run.collisions = c == "on";
    }
    if let Some(e) = a.engine {
        s.run.engine = engine_of(e);
    }
    let record = a.record.apply(&mut s);
    s.validate().map_err(|e| e.to_string())?;
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the swarm binary: {e}"))?;
    let launch = crate::supervisor::Launch {
        scenario: s,
        out: a.out,
        exe,
        startup_timeout: std::time::Duration::from_secs(60),
        resume: None,
        on_progress: None,
        record,
    };
    let summary = crate::supervisor::run(launch).map_err(|e| e.to_string())?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&summary).map_err(|e| e.to_string())?);
    } else {
        print_summary(&summary);
    }
    Ok(())
}

/// Prints a run summary for a person.
pub fn print_summary(s: &crate::supervisor::Summary) {
    println!("run folder        {}", s.run_dir.display());
    println!("status            {}", s.status);
    let robots = s.processes.iter().filter(|p| p.role == "leader" || p.role == "follower").count();
    let others: Vec<&str> = s.processes.iter().filter(|p| p.role == "learner" || p.role == "recorder").map(|p| p.role.as_str()).collect();
    let others = if others.is_empty() { String::new() } else { format!(" + {}", others.join(" + ")) };
    println!("processes         1 world + {robots} robots{others} (pids {}..)", s.processes.first().map(|p| p.pid).unwrap_or(0));
    println!("ticks             {} ({} rounds x {} arenas)", s.ticks, s.rounds, s.arenas);
    println!(
        "tick latency      p50 {:.0} us, p99 {:.0} us, max {:.0} us",
        s.tick_latency_us.p50, s.tick_latency_us.p99, s.tick_latency_us.max
    );
    println!("deadline misses   {}", s.deadline_misses);
    println!("rejected commands {}", s.rejected_commands);
    if let Some(m) = &s.metrics {
        println!(
            "episodes          {}: success {:.3} [{:.3}, {:.3}], chi {:.3}, J(T)/J(0) {:.3}",
            m.episodes, m.success, m.success_low, m.success_high, m.chi, m.j_ratio
        );
    }
    println!("wall time         {:.2} s", s.wall_s);
    print_recording(s);
}

/// Prints where the recording is and how to open it (or why there is none).
pub fn print_recording(s: &crate::supervisor::Summary) {
    match &s.recording {
        Some(r) => println!("recording         {}\n                  {}", r.display(), s.recording_note),
        None => println!("recording         {}", s.recording_note),
    }
}

fn child(a: ChildArgs, world: bool) -> Result<(), CliError> {
    let s = load(Some(&a.run_dir.join("scenario.toml")))?;
    let ns = crate::ipc::Namespace::new(&a.ns).map_err(|e| e.to_string())?;
    let names = crate::ipc::ServiceNames::new(a.prefix);
    if world {
        let opts = crate::world::WorldOptions {
            startup_timeout: std::time::Duration::from_millis(a.startup_timeout_ms),
            start_round: a.start_round,
        };
        // the world writes world-stats.json itself, before it closes its services
        let mut stats = crate::world::WorldStats::default();
        crate::world::run(&s, &ns, &names, &a.run_dir, &opts, &mut stats).map_err(|e| e.to_string())
    } else {
        let id = a.id.ok_or("a robot needs --id")?;
        let mut stats = crate::robot::RobotStats::default();
        let result = crate::robot::run(&s, &ns, &names, id, a.incarnation, &mut stats);
        let text = serde_json::to_string(&stats).map_err(|e| e.to_string())?;
        agents::write_atomic(&a.run_dir.join(format!("robot{id}-stats.json")), text.as_bytes())
            .map_err(|e| format!("cannot write robot{id}-stats.json: {e}"))?;
        result.map_err(|e| format!("robot {id}: {e}"))
    }
}

/// A progress display: a bar redrawn in place on a terminal, a plain line every 5 % otherwise.
pub struct Progress {
    total: u64,
    tty: bool,
    last_line: u64,
    start: Instant,
}

impl Progress {
    /// A display for `total` units of work on stderr.
    pub fn new(total: u64) -> Self {
        Self { total: total.max(1), tty: std::io::stderr().is_terminal(), last_line: 0, start: Instant::now() }
    }

    /// Shows that `done` units are done, with a free-form status.
    pub fn update(&mut self, done: u64, status: &str) {
        let mut err = std::io::stderr().lock();
        if self.tty {
            let width = 30;
            let filled = (done * width / self.total) as usize;
            let bar: String = "=".repeat(filled) + &" ".repeat(width as usize - filled);
            let _ = write!(err, "\r[{bar}] {done}/{} {status} ({:.1} s)  ", self.total, self.start.elapsed().as_secs_f64());
            if done == self.total {
                let _ = writeln!(err);
            }
        } else {
            let step = (self.total / 20).max(1);
            if done / step > self.last_line || done == self.total {
                self.last_line = done / step;
                let _ = writeln!(err, "{done}/{} {status} ({:.1} s)", self.total, self.start.elapsed().as_secs_f64());
            }
        }
    }
}

fn engine_of(e: EngineArg) -> crate::scenario::Engine {
    match e {
        EngineArg::Ideal => crate::scenario::Engine::Ideal,
        EngineArg::Rapier => crate::scenario::Engine::Rapier,
    }
}

fn train(a: TrainArgs) -> Result<(), CliError> {
    let mut s = load(a.scenario.as_deref())?;
    // a training run plays the training's arenas; --arenas sets both
    s.run.arenas = a.arenas.unwrap_or(s.train.arenas);
    s.train.arenas = s.run.arenas;
    override_common(&mut s, None, a.seed);
    if let Some(e) = a.episodes {
        s.train.episodes = e;
    }
    s.run.training = true;
    s.run.engine = engine_of(a.engine);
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
    s.validate().map_err(|e| e.to_string())?;
    let total = s.train.episodes as u64;
    let mut bar = Progress::new(total);
    let started = Instant::now();
    let qnet = if a.in_process {
        if a.resume.is_some() {
            return Err("--resume continues a training run through processes; drop --in-process".into());
        }
        let out = a.out.unwrap_or_else(|| PathBuf::from("qnet.json"));
        let out = if out.extension().is_some_and(|e| e == "json") { out } else { out.join("qnet.json") };
        if let Some(d) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(|e| format!("cannot create {}: {e}", d.display()))?;
        }
        let mut recent = std::collections::VecDeque::new();
        let learner = agents::train::train_in_process(&s.herding, &s.train, s.seed, s.run.arenas, |fit| {
            recent.push_back(fit.episode_return);
            if recent.len() > 100 {
                recent.pop_front();
            }
            let mean = recent.iter().sum::<f64>() / recent.len() as f64;
            bar.update(fit.version, &format!("return(100) {mean:+.4} loss {:.2e}", fit.loss));
        });
        learner.model().save(&out).map_err(|e| e.to_string())?;
        println!(
            "trained {total} episodes in process in {:.2} s (seed {}, {} arenas)",
            started.elapsed().as_secs_f64(),
            s.seed,
            s.run.arenas
        );
        println!("Q-network         {}", out.display());
        out
    } else {
        let exe = std::env::current_exe().map_err(|e| format!("cannot find the swarm binary: {e}"))?;
        let on_progress = Box::new(move |p: &crate::msg::LearnerProgress| {
            let rate = p.transitions as f64 / started.elapsed().as_secs_f64().max(1e-9);
            bar.update(p.episodes, &format!("{rate:.0} transitions/s, return(100) {:+.4} loss {:.2e}", p.mean_return, p.loss));
        });
        let launch = crate::supervisor::Launch {
            scenario: s.clone(),
            out: a.out,
            exe,
            startup_timeout: std::time::Duration::from_secs(60),
            resume: a.resume,
            on_progress: Some(on_progress),
            record,
        };
        let summary = crate::supervisor::run(launch).map_err(|e| e.to_string())?;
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
        summary.qnet.clone().ok_or("the learner wrote no Q-network")?
    };
    if !a.no_eval {
        let model = agents::qnet::QModel::load(&qnet).map_err(|e| e.to_string())?;
        let mut policy = agents::policy::Greedy::new(model, s.herding.clone(), qnet.display().to_string())?;
        let r = evaluate(&s.herding, &mut policy, &EvalConfig { episodes: 1000, horizon: s.herding.horizon, seed: 0 });
        println!();
        print_report(&format!("greedy on {} (swarm eval --policy {})", qnet.display(), qnet.display()), &r);
    }
    Ok(())
}

fn learner_child(a: ChildArgs) -> Result<(), CliError> {
    let s = load(Some(&a.run_dir.join("scenario.toml")))?;
    let ns = crate::ipc::Namespace::new(&a.ns).map_err(|e| e.to_string())?;
    let names = crate::ipc::ServiceNames::new(a.prefix);
    let mut stats = crate::learner::LearnerStats::default();
    let result = crate::learner::run(&s, &ns, &names, &a.run_dir, a.resume.as_deref(), a.incarnation as u64, &mut stats);
    let text = serde_json::to_string_pretty(&stats).map_err(|e| e.to_string())?;
    agents::write_atomic(&a.run_dir.join("learner-stats.json"), text.as_bytes())
        .map_err(|e| format!("cannot write learner-stats.json: {e}"))?;
    result.map_err(|e| format!("learner: {e}"))
}

/// Prints an evaluation report as a table.
pub fn print_report(policy: &str, r: &EvalReport) {
    println!("policy            {policy}");
    println!("episodes          {}", r.episodes);
    println!("horizon T         {}", r.horizon);
    println!("success@T         {:.3}  (95% Wilson {:.3} .. {:.3})", r.success, r.success_low, r.success_high);
    println!("chi(T)            {:.3}", r.chi);
    println!("J(T)/J(0)         {:.3}", r.j_ratio);
    match r.median_first_success {
        Some(t) => println!("first success     median tick {t} ({} of {} episodes got there)", r.ever_success, r.episodes),
        None => println!("first success     never"),
    }
}

fn eval(a: EvalArgs) -> Result<(), CliError> {
    let s = load(a.scenario.scenario.as_deref())?;
    if a.episodes == 0 || a.horizon == 0 {
        return Err("--episodes and --horizon must be at least 1".into());
    }
    let mut policy = a.policy.build(&s.herding)?;
    let r = evaluate(&s.herding, policy.as_mut(), &EvalConfig { episodes: a.episodes, horizon: a.horizon, seed: a.seed });
    if a.json {
        println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
    } else {
        print_report(&a.policy.to_string(), &r);
    }
    Ok(())
}

/// One line of a trace: the state at the start of tick `tick`, the headings taken, R_t.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TraceLine {
    /// Arena index (runs only; absent in a rollout).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arena: Option<usize>,
    /// Episode.
    pub episode: u64,
    /// Tick within the episode.
    pub tick: usize,
    /// Leader positions.
    pub leaders: Vec<[f64; 2]>,
    /// Follower positions.
    pub followers: Vec<[f64; 2]>,
    /// Heading index of each leader (-1: no command arrived, held still).
    pub actions: Vec<i64>,
    /// J(t) - J(t+1).
    pub reward: f64,
}

/// Runs one in-process episode and returns its trace (the reference that runs are checked against).
pub fn rollout_trace(s: &Scenario, spec: &PolicySpec, seed: u64, episode: u64, horizon: usize) -> Result<Vec<TraceLine>, CliError> {
    let p = &s.herding;
    let mut policy = spec.build(p)?;
    let mut state: ArenaState = agents::eval::eval_start(p, seed, episode);
    // one random stream per leader, as every leader process has its own
    let mut rngs: Vec<Rng> = (0..p.leaders).map(|i| Rng::derive(Stream::Policy, seed, episode, i as u64)).collect();
    let mut out = vec![];
    for tick in 0..horizon {
        let actions: Vec<usize> = (0..p.leaders).map(|i| policy.heading(&state, i, &mut rngs[i])).collect();
        let next = model::step(&state, &actions, p);
        let reward = model::reward(&state, &next, p);
        let actions = actions.iter().map(|&k| k as i64).collect();
        out.push(TraceLine {
            arena: None,
            episode,
            tick,
            leaders: state.leaders.clone(),
            followers: state.followers.clone(),
            actions,
            reward,
        });
        state = next;
    }
    Ok(out)
}

fn rollout(a: RolloutArgs) -> Result<(), CliError> {
    let s = load(a.scenario.scenario.as_deref())?;
    let horizon = a.horizon.unwrap_or(s.herding.horizon);
    let trace = rollout_trace(&s, &a.policy, a.seed, a.episode, horizon)?;
    let mut out = std::io::stdout().lock();
    for line in trace {
        let text = serde_json::to_string(&line).map_err(|e| e.to_string())?;
        if writeln!(out, "{text}").is_err() {
            break; // a closed pipe (e.g. `| head`) ends the output quietly
        }
    }
    Ok(())
}
