//! The command line of a child process: the one type the supervisor builds it from and the
//! child parses it into, so that the two cannot drift apart.

use std::ffi::OsString;
use std::path::PathBuf;

/// What a child process is: the hidden `swarm` subcommand it runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChildRole {
    /// `swarm world`: the world process.
    World,
    /// `swarm robot`: a leader or follower process.
    Robot,
    /// `swarm learner`: the learner process of a training run.
    Learner,
    /// `swarm bench-echo`: the echo process of `swarm bench ipc`.
    Echo,
}

impl ChildRole {
    /// The subcommand.
    pub fn subcommand(self) -> &'static str {
        match self {
            ChildRole::World => "world",
            ChildRole::Robot => "robot",
            ChildRole::Learner => "learner",
            ChildRole::Echo => "bench-echo",
        }
    }
}

/// Where a child finds its run, and what it is within it.
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct ChildArgs {
    /// The run folder (holds scenario.toml).
    #[arg(long)]
    pub run_dir: PathBuf,
    /// The run's iceoryx2 namespace tag.
    #[arg(long)]
    pub ns: String,
    /// The run's service prefix.
    #[arg(long)]
    pub prefix: String,
    /// Robot id.
    #[arg(long)]
    pub id: Option<usize>,
    /// How long the world waits for the robots.
    #[arg(long, default_value_t = 60_000)]
    pub startup_timeout_ms: u64,
    /// The world's first episode round.
    #[arg(long, default_value_t = 0)]
    pub start_round: u64,
    /// The learner's checkpoint to resume from.
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// How many times this process was restarted.
    #[arg(long, default_value_t = 0)]
    pub incarnation: u32,
}

impl ChildArgs {
    /// The arguments of a child of the run in `run_dir` (namespace `ns`, services under `prefix`).
    pub fn new(run_dir: impl Into<PathBuf>, ns: impl Into<String>, prefix: impl Into<String>) -> Self {
        Self {
            run_dir: run_dir.into(),
            ns: ns.into(),
            prefix: prefix.into(),
            id: None,
            startup_timeout_ms: 60_000,
            start_round: 0,
            resume: None,
            incarnation: 0,
        }
    }

    /// The command line after the binary: the subcommand of `role`, then the flags that differ
    /// from their defaults.
    pub fn to_args(&self, role: ChildRole) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec![role.subcommand().into()];
        let mut flag = |name: &str, value: OsString| {
            a.push(format!("--{name}").into());
            a.push(value);
        };
        flag("run-dir", self.run_dir.clone().into());
        flag("ns", self.ns.clone().into());
        flag("prefix", self.prefix.clone().into());
        if let Some(id) = self.id {
            flag("id", id.to_string().into());
        }
        if self.startup_timeout_ms != 60_000 {
            flag("startup-timeout-ms", self.startup_timeout_ms.to_string().into());
        }
        if self.start_round != 0 {
            flag("start-round", self.start_round.to_string().into());
        }
        if let Some(r) = &self.resume {
            flag("resume", r.clone().into());
        }
        if self.incarnation != 0 {
            flag("incarnation", self.incarnation.to_string().into());
        }
        a
    }

    /// A process command of `exe` running `role` with these arguments.
    pub fn command(&self, exe: &std::path::Path, role: ChildRole) -> std::process::Command {
        let mut c = std::process::Command::new(exe);
        c.args(self.to_args(role));
        c
    }
}

/// `swarm host`: the agent of a robot host (it joins a run over zenoh, creates the run's
/// namespace on its host, relays the tick and starts the robots the supervisor places on it).
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct HostArgs {
    /// Listen for the supervisor on this zenoh endpoint (quic/ADDRESS:PORT; tls/ or tcp/ when
    /// the run's transport is TLS or plain TCP); only it is bound.
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "connect", required_unless_present = "connect")]
    pub listen: Option<String>,
    /// Connect to the supervisor's host at this zenoh endpoint (one of its `[hosts] listen`).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// This host's credentials: `hosts/<name>.json` in the supervisor's run folder, or in the
    /// folder `swarm credentials` made.
    #[arg(long, value_name = "FILE")]
    pub secret: PathBuf,
    /// This host's name in the scenario's `[[hosts.remote]]` (default: the name its credentials
    /// prove; given, it must be that name).
    #[arg(long)]
    pub name: Option<String>,
    /// Where the host's run folders go (`<work>/<run>-<name>`: scenario, logs, robot statistics).
    #[arg(long, value_name = "DIR", default_value = "runs")]
    pub work: PathBuf,
    /// Give up when no supervisor joined this host within this many seconds (0: wait forever).
    #[arg(long, default_value_t = 120)]
    pub wait_s: u64,
}

/// Where `swarm-recorder --connect` streams to when no URL is given.
pub const DEFAULT_CONNECT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// The command line of the recorder process (`swarm-recorder`) that the supervisor builds;
/// the recorder parses it with these same definitions (and adds options of its own).
#[derive(Debug, Clone, PartialEq, Eq, clap::Args)]
pub struct RecorderArgs {
    /// The run folder (holds scenario.toml; the recording goes there by default).
    #[arg(long)]
    pub run_dir: PathBuf,
    /// The run's iceoryx2 namespace tag.
    #[arg(long)]
    pub ns: String,
    /// The run's service prefix (e.g. swarm/paper-20250101-120000-abc).
    #[arg(long)]
    pub prefix: String,
    /// Also stream to a viewer spawned from the `rerun` binary on PATH (file only if there is none).
    #[arg(long)]
    pub viewer: bool,
    /// Also stream to a running viewer at URL.
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = DEFAULT_CONNECT_URL)]
    pub connect: Option<String>,
    /// Full trajectories (discs, graph, headings) and per-tick metrics only for every K-th
    /// episode and the last round; every episode's outcome is recorded.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub trajectory_every: u64,
    /// Create this file once the ports and the recording are open (the supervisor waits for it
    /// before it starts the robots), right after the `connected` line is printed.
    #[arg(long, value_name = "FILE")]
    pub ready_file: Option<PathBuf>,
}

impl RecorderArgs {
    /// The command line after the binary.
    pub fn to_args(&self) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec![];
        let mut flag = |name: &str, value: OsString| {
            a.push(format!("--{name}").into());
            a.push(value);
        };
        flag("run-dir", self.run_dir.clone().into());
        flag("ns", self.ns.clone().into());
        flag("prefix", self.prefix.clone().into());
        flag("trajectory-every", self.trajectory_every.to_string().into());
        if let Some(f) = &self.ready_file {
            flag("ready-file", f.clone().into());
        }
        if let Some(url) = &self.connect {
            flag("connect", url.clone().into());
        }
        if self.viewer {
            a.push("--viewer".into());
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Wrapper {
        #[command(subcommand)]
        child: Sub,
    }
    #[derive(Debug, clap::Subcommand)]
    enum Sub {
        World(ChildArgs),
        Robot(ChildArgs),
        Learner(ChildArgs),
        #[command(name = "bench-echo")]
        Echo(ChildArgs),
    }

    fn parse(args: Vec<OsString>) -> (ChildRole, ChildArgs) {
        let w =
            Wrapper::try_parse_from(std::iter::once(OsString::from("swarm")).chain(args)).expect("the child parses its own command line");
        match w.child {
            Sub::World(a) => (ChildRole::World, a),
            Sub::Robot(a) => (ChildRole::Robot, a),
            Sub::Learner(a) => (ChildRole::Learner, a),
            Sub::Echo(a) => (ChildRole::Echo, a),
        }
    }

    #[test]
    fn what_the_supervisor_builds_the_child_parses_back() {
        let mut a = ChildArgs::new("runs/a b", "3f9a", "swarm/a b");
        assert_eq!(parse(a.to_args(ChildRole::World)), (ChildRole::World, a.clone()));
        a.id = Some(17);
        a.incarnation = 2;
        assert_eq!(parse(a.to_args(ChildRole::Robot)), (ChildRole::Robot, a.clone()));
        a.id = None;
        a.resume = Some("old/checkpoint.bin".into());
        a.start_round = 12;
        a.startup_timeout_ms = 5;
        assert_eq!(parse(a.to_args(ChildRole::Learner)), (ChildRole::Learner, a.clone()));
        let args = a.to_args(ChildRole::Echo);
        assert_eq!(args[0], "bench-echo");
        assert_eq!(parse(args).1.start_round, 12);
    }

    #[derive(Debug, Parser)]
    struct Recorder {
        #[command(flatten)]
        run: RecorderArgs,
    }

    #[test]
    fn the_recorders_command_line_parses_back() {
        let mut r = RecorderArgs {
            run_dir: "runs/a".into(),
            ns: "3f".into(),
            prefix: "swarm/a".into(),
            viewer: false,
            connect: None,
            trajectory_every: 100,
            ready_file: Some("runs/a/recorder.ready".into()),
        };
        let back =
            |r: &RecorderArgs| Recorder::try_parse_from(std::iter::once(OsString::from("swarm-recorder")).chain(r.to_args())).unwrap().run;
        assert_eq!(back(&r), r);
        r.viewer = true;
        r.connect = Some("rerun+http://h:1/proxy".into());
        assert_eq!(back(&r), r);
    }
}
