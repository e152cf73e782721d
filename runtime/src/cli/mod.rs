//! The `swarm` command line: a thin layer that parses arguments and calls into the library,
//! one file per command ([`run`], [`train`], [`eval`], [`rollout`], [`stress`], [`bench`], ...;
//! the hidden subcommands of the children in [`child`]); what they print in [`print`]; the rules
//! every flag follows in [`flags`]. Errors reach the user as one line (`swarm: error: ...`).

pub mod bench;
pub mod child;
pub mod completions;
pub mod echo;
pub mod eval;
pub mod export;
pub mod flags;
pub mod host;
pub mod logs;
pub mod plot;
pub mod print;
pub mod ps;
pub mod rollout;
pub mod run;
pub mod scenario;
pub mod stop;
pub mod stress;
pub mod top;
pub mod train;
pub mod world;

use crate::child::ChildArgs;
use crate::scenario::Scenario;
use agents::policy::PolicySpec;
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

/// An error for the user: what failed, in one line.
pub type CliError = anyhow::Error;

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
    /// Train the leaders' Q-function (the scenario's learner; `scenarios/paper.toml` is the paper's protocol).
    Train(train::TrainArgs),
    /// Draw a training run's learning curves (its progress.csv) to a PNG: return, loss, validation success.
    Plot(plot::PlotArgs),
    /// Evaluate a policy with the model's protocol (docs/model.md): held-out starts, greedy, no exploration.
    Eval(eval::EvalArgs),
    /// Run one episode in process and print it as JSON lines, one tick a line.
    Rollout(rollout::RolloutArgs),
    /// Write what a learned leader needs elsewhere: `robotarium`, a Robotarium experiment script.
    Export(export::ExportArgs),
    /// Print the embedded default scenario (a template for your own), or `--reference`: every field's type, default, range and unit.
    Scenario(scenario::ScenarioArgs),
    /// Launch a swarm: a world process, one process per robot, over iceoryx2.
    Run(run::RunArgs),
    /// Stress-test a swarm: many robots, real-time ticks, injected faults; reports figures.
    Stress(stress::StressArgs),
    #[command(about = bench::about())]
    Bench(bench::BenchArgs),
    /// The swarms running on this host: folder, scenario, start, tick, processes alive, restarts.
    Ps(ps::PsArgs),
    /// Prints a running swarm's messages as JSON lines: state, cmd/ID, metrics, transitions, weights, events.
    Echo(echo::EchoArgs),
    /// The rate of a running swarm's messages on a service, each second.
    Hz(echo::EchoArgs),
    /// A run's process logs merged by time; `--follow` while it runs.
    Logs(logs::LogsArgs),
    /// Ends a running swarm as Ctrl-C at its supervisor would.
    Stop(stop::StopArgs),
    /// Watch a running swarm live: tick rate and latency, misses, restarts, every process's CPU, memory and last command, the learner.
    Top(top::TopArgs),
    /// The agent of a robot host: joins a run over zenoh, relays its tick, runs the robots the supervisor places here.
    Host(crate::child::HostArgs),
    /// Make the credentials of a scenario's hosts ahead, for agents that listen and so start before the run.
    Credentials(host::CredentialsArgs),
    /// Print a shell's completion script, e.g. `swarm completions bash > ~/.local/share/bash-completion/completions/swarm`.
    Completions(completions::CompletionsArgs),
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
    #[command(hide = true, name = "bench-echo")]
    BenchEcho(ChildArgs),
}

/// How a run is recorded to rerun (shared by `run`, `train` and `stress`).
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Do not record the run (by default the `swarm-recorder` next to this binary writes
    /// RUN_DIR/recording.rrd; open it with `rerun RUN_DIR/recording.rrd`).
    #[arg(long)]
    no_record: bool,
    /// Also stream the recording to a rerun viewer started for it (the `rerun` on PATH; the
    /// file only when there is none).
    #[arg(long)]
    viewer: bool,
    /// Also stream the recording to a running viewer (default URL rerun+http://127.0.0.1:9876/proxy).
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = crate::child::DEFAULT_CONNECT_URL)]
    connect: Option<String>,
    /// Full trajectories (discs, graph, headings) for every K-th episode and the last round;
    /// metrics for every tick (default: the scenario's `record_every`; `swarm train`: 100).
    #[arg(long, value_name = "K", value_parser = flags::field::<u64>("run.record_every"))]
    record_every: Option<u64>,
    /// The recorder binary (default: swarm-recorder next to this binary).
    #[arg(long, value_name = "PATH")]
    recorder: Option<PathBuf>,
}

impl RecordArgs {
    /// Applies the options to the scenario; the supervisor's recording options.
    pub fn apply(&self, s: &mut Scenario) -> crate::supervisor::RecordOptions {
        if self.no_record {
            s.run.record = false;
        }
        if let Some(k) = self.record_every {
            s.run.record_every = k as usize;
        }
        crate::supervisor::RecordOptions { recorder: self.recorder.clone(), viewer: self.viewer, connect: self.connect.clone() }
    }
}

/// The scenario argument every command takes first: a TOML file, or the embedded default.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArg {
    /// Scenario file (TOML); the embedded default (`swarm scenario`) when omitted.
    #[arg(value_name = "SCENARIO.toml")]
    pub scenario: Option<PathBuf>,
}

impl ScenarioArg {
    /// The scenario it names, read but not validated: the command applies its flags, then
    /// validates it once ([`flags::Build::check`]).
    pub fn read(&self) -> Result<flags::Build, CliError> {
        flags::Build::read(self)
    }
}

/// The help of a `--policy` flag: every form [`PolicySpec`] parses (its long form says what
/// each is).
pub fn policy_help(what: &str) -> String {
    let forms: Vec<&str> = PolicySpec::FORMS.iter().map(|f| f.0).collect();
    format!("{what}: {}", forms.join(", "))
}

/// The long help of a `--policy` flag: a line per form.
pub fn policy_long_help(what: &str) -> String {
    let forms: Vec<String> = PolicySpec::FORMS.iter().map(|(form, _, doc)| format!("  {form:<16} {doc}")).collect();
    format!("{what}:\n{}", forms.join("\n"))
}

/// The world's integrator on the command line.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum EngineArg {
    /// The paper's point masses.
    Ideal,
    /// rapier2d discs and walls.
    Rapier,
}

impl std::fmt::Display for EngineArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = clap::ValueEnum::to_possible_value(self).map(|v| v.get_name().to_string()).unwrap_or_default();
        f.write_str(&v)
    }
}

impl From<EngineArg> for crate::scenario::Engine {
    fn from(e: EngineArg) -> Self {
        match e {
            EngineArg::Ideal => crate::scenario::Engine::Ideal,
            EngineArg::Rapier => crate::scenario::Engine::Rapier,
        }
    }
}

/// Parses the process arguments and runs the command; returns the exit code.
pub fn main() -> i32 {
    iceoryx2::prelude::set_log_level(iceoryx2::prelude::LogLevel::Error);
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if e.kind() == clap::error::ErrorKind::ValueValidation => {
            eprintln!("swarm: error: {}", one_line(&e));
            return 2;
        }
        Err(e) => e.exit(),
    };
    let child = matches!(cli.command, Command::World(_) | Command::Robot(_) | Command::Learner(_) | Command::BenchEcho(_));
    if !child {
        // what the supervisor's own threads (the hosts' relays and queues among them) warn of:
        // a message it could not deliver is said, not lost in silence (the children log to
        // their files)
        init_logging("hosts=warn,runtime=warn,agents=warn,robotarium=warn", false);
    }
    match dispatch(cli) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("swarm: error: {e}");
            1
        }
    }
}

/// Log lines to stderr, filtered by `RUST_LOG` or else `default`; `timed`: each with its UTC
/// time stamp (a child's, whose stderr is its log file), or none (the terminal's).
fn init_logging(default: &str, timed: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let fmt = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(false).with_target(false);
    let _ = if timed { fmt.try_init() } else { fmt.without_time().try_init() };
}

/// A flag's refused value as one line: `invalid value '0' for '--episodes <EPISODES>': at least 1 ...`.
fn one_line(e: &clap::Error) -> String {
    let text = e.to_string();
    let first = text.lines().next().unwrap_or_default();
    first.strip_prefix("error: ").unwrap_or(first).to_string()
}

fn dispatch(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Train(a) => train::train(a),
        Command::Plot(a) => plot::plot(a),
        Command::Eval(a) => eval::eval(a),
        Command::Rollout(a) => rollout::rollout(a),
        Command::Export(a) => export::export(a),
        Command::Scenario(a) => scenario::scenario(a),
        Command::Completions(a) => completions::completions(a),
        Command::Bench(a) => bench::bench(a),
        Command::Run(a) => run::run(a),
        Command::Stress(a) => stress::stress(a),
        Command::Top(a) => top::top(a),
        Command::World(a) => child::world(a),
        Command::Robot(a) => child::robot(a),
        Command::Learner(a) => child::learner(a),
        Command::BenchEcho(a) => child::echo(a),
        Command::Ps(a) => ps::ps(a),
        Command::Echo(a) => echo::echo(a),
        Command::Hz(a) => echo::hz(a),
        Command::Stop(a) => stop::stop(a),
        Command::Logs(a) => logs::logs(a),
        Command::Host(a) => host::host(a),
        Command::Credentials(a) => host::credentials(a),
    }
}

/// The `swarm` binary that is running (the children run from it).
fn current_exe() -> Result<PathBuf, CliError> {
    std::env::current_exe().map_err(|e| anyhow::anyhow!("cannot find the swarm binary: {e}"))
}

#[cfg(test)]
mod flag_tests;

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &str) -> Command {
        Cli::try_parse_from(std::iter::once("swarm").chain(args.split_whitespace())).expect("parses").command
    }

    #[test]
    fn every_command_takes_the_scenario_as_its_first_argument() {
        let path = Some(PathBuf::from("s.toml"));
        match parse("eval s.toml --policy drive") {
            Command::Eval(a) => assert_eq!(a.scenario.scenario, path),
            c => panic!("{c:?}"),
        }
        match parse("rollout s.toml --policy greedy --episode 3") {
            Command::Rollout(a) => assert_eq!(a.scenario.scenario, path),
            c => panic!("{c:?}"),
        }
        for cmd in ["run s.toml", "train s.toml", "stress s.toml"] {
            let got = match parse(cmd) {
                Command::Run(a) => a.scenario.scenario,
                Command::Train(a) => a.scenario.scenario,
                Command::Stress(a) => a.scenario.scenario,
                c => panic!("{c:?}"),
            };
            assert_eq!(got, path, "{cmd}");
        }
        assert!(Cli::try_parse_from(["swarm", "eval", "--scenario", "s.toml", "--policy", "drive"]).is_err(), "one form only");
    }

    #[test]
    fn a_stress_run_with_kills_restarts_its_robots_and_a_crowd_has_no_collisions() {
        let Command::Stress(a) = parse("stress --leaders 2 --followers 300 --ticks 50 --kill robot:3@10 --rate 20") else { panic!() };
        let s = stress::stress_scenario(&a).expect("a valid stress scenario");
        assert_eq!((s.herding.leaders, s.herding.followers, s.herding.horizon, s.run.episodes), (2, 300, 50, 1));
        assert_eq!(s.faults, [crate::scenario::Fault::parse_kill("robot:3@10").unwrap()]);
        assert_eq!(s.restart.robot.policy, crate::scenario::RestartKind::OnFailure);
        assert_eq!((s.run.mode, s.run.rate_hz), (crate::scenario::Mode::RealTime, 20.0));
        // 302 discs of 5.5 cm cover more than a third of 6 m^2
        assert!(!s.run.collisions && s.run.substeps == 1);
        let Command::Stress(few) = parse("stress --ticks 10") else { panic!() };
        let s = stress::stress_scenario(&few).unwrap();
        assert!(s.run.collisions && s.faults.is_empty());
        assert_eq!(s.restart.robot.policy, crate::scenario::RestartKind::Never);
        let Command::Stress(bad) = parse("stress --kill robot3@10") else { panic!() };
        assert!(stress::stress_scenario(&bad).unwrap_err().to_string().contains("unknown target `robot3`"));
    }
}
