//! Scenario files: the herding world, the training protocol and how a run is executed, in TOML.
//!
//! Every field is optional and defaults to [`DEFAULT_SCENARIO`], embedded in the binary: the
//! paper's task with this project's learner. Unknown keys and bad values are errors that name the field, its value, and (for
//! syntax and type errors) the line and column.
//!
//! ```
//! let s = runtime::scenario::Scenario::from_toml("[herding]\nfollowers = 3\n", "inline").unwrap();
//! assert_eq!(s.herding.followers, 3);
//! assert_eq!(s.herding.leaders, 1);
//! let e = runtime::scenario::Scenario::from_toml("[herding]\nfollowers = 0\n", "inline").unwrap_err();
//! assert!(e.to_string().contains("herding.followers"));
//! ```

use agents::model::{HerdingParams, InvalidParam, TrainParams};
use agents::policy::PolicySpec;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;

/// The paper's scenario, as shipped.
pub const DEFAULT_SCENARIO: &str = include_str!("../scenarios/default.toml");

/// Which world integrates the robots' commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    /// rapier2d: discs, walls as colliders, substeps, contacts.
    Rapier,
    /// The paper's point masses integrated exactly as the herding model does (f64, one step per
    /// tick): training through processes then equals in-process training bit for bit.
    Ideal,
}

/// How the world paces ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Every tick waits for every command (or `tick_deadline_ms`): reproducible bit for bit.
    LockStep,
    /// A fixed tick rate (`rate_hz`): a command that misses its tick is dropped, the robot held still.
    RealTime,
}

/// What a leader sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Visibility {
    /// Every robot of its arena (the paper's assumption).
    Full,
    /// Only followers within delta (the paper's open limitation); other leaders are always seen.
    Delta,
}

/// When the supervisor restarts a process of a role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartKind {
    /// Never restarted: a process that fails (or a learner that ends) before the run is over
    /// fails the run.
    Never,
    /// Restart after a non-zero exit or a signal.
    OnFailure,
    /// Restart after any exit before the run's end.
    Always,
}

/// A restart policy, as process supervisors know it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RestartPolicy {
    /// When to restart.
    pub policy: RestartKind,
    /// Most restarts within `window_s`.
    pub max: u32,
    /// Wait before a restart, doubled after each restart in the window.
    pub backoff_ms: u64,
    /// The window over which `max` counts, seconds.
    pub window_s: u64,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self { policy: RestartKind::Never, max: 3, backoff_ms: 50, window_s: 60 }
    }
}

/// Restart policies per role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Restarts {
    /// Leaders and followers.
    pub robot: RestartPolicy,
    /// The learner (restarts from its last checkpoint; leaders resend what it had not saved).
    pub learner: RestartPolicy,
}

/// What a fault does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FaultKind {
    /// The process dies (SIGKILL) at the tick.
    Kill,
    /// The robot stops answering for `duration_ms`.
    Stall,
    /// The robot commands NaN velocities for `ticks` ticks.
    Nan,
    /// The robot commands 1e6 m/s for `ticks` ticks.
    Huge,
}

/// An injected fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fault {
    /// `robot:ID` or `learner`.
    pub target: String,
    /// What happens.
    pub kind: FaultKind,
    /// The run tick (robots) or the episodes fitted (learner) at which it happens.
    pub at: u64,
    /// Stall length, milliseconds.
    #[serde(default)]
    pub duration_ms: u64,
    /// Ticks of bad commands.
    #[serde(default = "one")]
    pub ticks: u64,
}

fn one() -> u64 {
    1
}

impl Fault {
    /// The robot id it targets, if it targets a robot.
    pub fn robot(&self) -> Option<usize> {
        self.target.strip_prefix("robot:").and_then(|i| i.parse().ok())
    }

    /// Parses `ROLE:ID@TICK` (`robot:3@100`, `learner@50`) as a kill.
    pub fn parse_kill(s: &str) -> Result<Self, String> {
        let (target, at) = s.split_once('@').ok_or_else(|| format!("kill `{s}`: expected ROLE:ID@TICK, e.g. robot:3@100 or learner@50"))?;
        let at = at.parse::<u64>().map_err(|e| format!("kill `{s}`: tick `{at}`: {e}"))?;
        let f = Self { target: target.to_string(), kind: FaultKind::Kill, at, duration_ms: 0, ticks: 1 };
        if f.target != "learner" && f.robot().is_none() {
            return Err(format!("kill `{s}`: unknown target `{target}`: expected robot:ID or learner"));
        }
        Ok(f)
    }
}

/// How a run executes: its policy, episodes, arenas and physical world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunParams {
    /// The leaders' policy.
    pub policy: PolicySpec,
    /// Episodes per arena for `swarm run`.
    pub episodes: usize,
    /// Independent arenas B served by the same processes.
    pub arenas: usize,
    /// Robot discs collide with each other (walls always stop them).
    pub collisions: bool,
    /// Physics substeps per tick.
    pub substeps: u32,
    /// How long the world waits for a tick's commands before it holds the late robots still.
    pub tick_deadline_ms: u64,
    /// Episodes between learner checkpoints.
    pub checkpoint_every: usize,
    /// The world's integrator.
    pub engine: Engine,
    /// Lock-step or real-time ticks.
    pub mode: Mode,
    /// Ticks per second in real-time mode.
    pub rate_hz: f64,
    /// What leaders see.
    pub visibility: Visibility,
    /// Random robot kills per second of wall time (a fault injector of the supervisor).
    pub kill_rate_hz: f64,
    /// Write the trace of every K-th round (all its arenas) and of the last round (1: every round).
    pub trace_every: usize,
    /// Set by `swarm train`: leaders explore and stream transitions to a learner, episodes start
    /// from the training stream.
    pub training: bool,
    /// Record the run to `recording.rrd` in the run folder (the `swarm-recorder` process).
    pub record: bool,
    /// Full trajectories in the recording (discs, graph, headings) for every K-th episode and
    /// the last round; metrics for every tick of every episode.
    pub record_every: usize,
}

impl Default for RunParams {
    fn default() -> Self {
        Self {
            policy: PolicySpec::Drive,
            episodes: 1,
            arenas: 1,
            collisions: true,
            substeps: 10,
            tick_deadline_ms: 2000,
            checkpoint_every: 500,
            engine: Engine::Rapier,
            trace_every: 1,
            training: false,
            mode: Mode::LockStep,
            rate_hz: 20.0,
            visibility: Visibility::Full,
            kill_rate_hz: 0.0,
            record: true,
            record_every: 1,
        }
    }
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A name for run folders and logs.
    pub name: String,
    /// The one seed all randomness derives from.
    pub seed: u64,
    /// The herding world and task.
    pub herding: HerdingParams,
    /// The training protocol.
    pub train: TrainParams,
    /// Execution.
    pub run: RunParams,
    /// Restart policies per role.
    pub restart: Restarts,
    /// Injected faults.
    pub faults: Vec<Fault>,
    /// The robot hosts of a run spread over several hosts (none: every process on this host).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hosts: Option<HostsParams>,
}

/// `[hosts]`: the hosts a run's robots run on beside the world's own. The world, the
/// supervisor, the recorder and the learner run on the host of the supervisor; each robot host
/// runs `swarm host` (the host agent) and the robots placed on it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HostsParams {
    /// The zenoh endpoints (`tcp/ADDRESS:PORT`) this host listens on for agents started with
    /// `swarm host --connect`; nothing else is bound.
    pub listen: Vec<String>,
    /// A file holding the run's secret (`swarm:<password>`), for agents that listen and so
    /// were started before the run; without it the supervisor generates a fresh one into the
    /// run folder (`secret`).
    pub secret: Option<std::path::PathBuf>,
    /// How long a robot host's relay waits for its robots' commands before it sends the batch
    /// it has, milliseconds; 0: nine tenths of the world's deadline.
    pub batch_deadline_ms: u64,
    /// How long the supervisor waits for every host to join, milliseconds.
    pub join_timeout_ms: u64,
    /// A robot host is lost after this long without a word from it, milliseconds; 0: 2000.
    pub host_silence_ms: u64,
    /// An agent stops its robots after this long without a word from the supervisor,
    /// milliseconds; 0: 5000.
    pub supervisor_silence_ms: u64,
    /// The robot hosts.
    pub remote: Vec<RemoteHost>,
}

/// One robot host of `[hosts]` (`[[hosts.remote]]`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RemoteHost {
    /// Its name, as its agent is started with (`swarm host --name NAME`).
    pub name: String,
    /// The robot ids it runs.
    pub robots: Vec<usize>,
    /// Or how many robots it runs: the highest ids no host has taken yet, hosts in order.
    pub count: usize,
    /// The endpoint its agent listens on (`swarm host --listen`); the supervisor connects
    /// there. Without it the agent connects to one of `listen`.
    pub endpoint: Option<String>,
}

impl HostsParams {
    /// After how long without a word a robot host is lost.
    pub fn host_silence(&self) -> std::time::Duration {
        std::time::Duration::from_millis(if self.host_silence_ms == 0 { 2000 } else { self.host_silence_ms })
    }

    /// After how long without a word from the supervisor an agent stops its robots.
    pub fn supervisor_silence(&self) -> std::time::Duration {
        std::time::Duration::from_millis(if self.supervisor_silence_ms == 0 { 5000 } else { self.supervisor_silence_ms })
    }

    /// Where every robot runs: `None` on this host, `Some(k)` on `remote[k]`; or what is wrong.
    pub fn placement(&self, robots: usize) -> Result<Vec<Option<usize>>, InvalidParam> {
        let bad = |field: String, value: String, expected: &'static str| InvalidParam { field, value, expected };
        let mut at: Vec<Option<usize>> = vec![None; robots];
        for (k, h) in self.remote.iter().enumerate() {
            for &r in &h.robots {
                if r >= robots {
                    return Err(bad(format!("hosts.remote[{k}].robots"), r.to_string(), "robot ids below leaders + followers"));
                }
                if at[r].is_some() {
                    return Err(bad(format!("hosts.remote[{k}].robots"), r.to_string(), "a robot on one host only"));
                }
                at[r] = Some(k);
            }
        }
        for (k, h) in self.remote.iter().enumerate() {
            for _ in 0..h.count {
                let Some(r) = (0..robots).rev().find(|&r| at[r].is_none()) else {
                    return Err(bad(format!("hosts.remote[{k}].count"), h.count.to_string(), "no more robots than the scenario has"));
                };
                at[r] = Some(k);
            }
        }
        Ok(at)
    }

    /// Checks names, endpoints and the placement of `robots` robots (`leaders` of them
    /// leaders; in training they stay on this host, beside the learner).
    pub fn validate(&self, robots: usize, leaders: usize, training: bool) -> Result<(), InvalidParam> {
        let bad = |field: String, value: String, expected: &'static str| InvalidParam { field, value, expected };
        let endpoint_ok = |e: &str| {
            e.strip_prefix("tcp/").and_then(|a| a.rsplit_once(':')).is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok())
        };
        // the hosts speak every 200 ms: a silence shorter than two of those is no silence
        for (field, ms) in [("hosts.host_silence_ms", self.host_silence_ms), ("hosts.supervisor_silence_ms", self.supervisor_silence_ms)] {
            if ms != 0 && ms < 400 {
                return Err(bad(field.into(), ms.to_string(), "0 (the default) or at least 400"));
            }
        }
        for (i, e) in self.listen.iter().enumerate() {
            if !endpoint_ok(e) {
                return Err(bad(format!("hosts.listen[{i}]"), format!("{e:?}"), "a zenoh TCP endpoint tcp/ADDRESS:PORT"));
            }
        }
        for (k, h) in self.remote.iter().enumerate() {
            let name_ok =
                !h.name.is_empty() && h.name.len() <= 64 && h.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !name_ok {
                return Err(bad(format!("hosts.remote[{k}].name"), format!("{:?}", h.name), "letters, digits, - and _ (at most 64)"));
            }
            if self.remote[..k].iter().any(|o| o.name == h.name) {
                return Err(bad(format!("hosts.remote[{k}].name"), format!("{:?}", h.name), "a name used once"));
            }
            match &h.endpoint {
                Some(e) if !endpoint_ok(e) => {
                    return Err(bad(format!("hosts.remote[{k}].endpoint"), format!("{e:?}"), "a zenoh TCP endpoint tcp/ADDRESS:PORT"))
                }
                None if self.listen.is_empty() => {
                    return Err(bad(
                        format!("hosts.remote[{k}].endpoint"),
                        "none".into(),
                        "an endpoint the host listens on, or hosts.listen for the hosts to connect to",
                    ))
                }
                _ => {}
            }
        }
        let at = self.placement(robots)?;
        if training {
            if let Some(r) = (0..leaders.min(robots)).find(|&r| at[r].is_some()) {
                return Err(bad(
                    "hosts.remote".into(),
                    format!("leader {r}"),
                    "leaders of a training run on the learner's host (transitions and weights are not bridged)",
                ));
            }
        }
        Ok(())
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "herding".into(),
            seed: 0,
            herding: HerdingParams::default(),
            train: TrainParams::default(),
            run: RunParams::default(),
            restart: Restarts::default(),
            faults: vec![],
            hosts: None,
        }
    }
}

/// Why a scenario could not be used.
#[derive(Debug)]
pub enum ScenarioError {
    /// The file could not be read.
    Read(String, std::io::Error),
    /// TOML syntax or type error (its message carries line and column).
    Parse(String, String),
    /// A value is out of range.
    Invalid(String, InvalidParam),
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Read(src, e) => write!(f, "scenario {src}: cannot read: {e}"),
            Self::Parse(src, e) => write!(f, "scenario {src}: {}", e.trim_end()),
            Self::Invalid(src, e) => write!(f, "scenario {src}: {e}"),
        }
    }
}

impl std::error::Error for ScenarioError {}

impl Scenario {
    /// Parses and validates a scenario; `source` names it in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse(source.into(), e.to_string()))?;
        s.validate().map_err(|e| ScenarioError::Invalid(source.into(), e))?;
        Ok(s)
    }

    /// Reads a scenario file, or the embedded default when `path` is `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, ScenarioError> {
        match path {
            None => Self::from_toml(DEFAULT_SCENARIO, "(embedded default)"),
            Some(p) => {
                let name = p.display().to_string();
                let text = std::fs::read_to_string(p).map_err(|e| ScenarioError::Read(name.clone(), e))?;
                Self::from_toml(&text, &name)
            }
        }
    }

    /// Checks every section; the error names the field as `section.field`.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        fn prefix(section: &'static str) -> impl Fn(InvalidParam) -> InvalidParam {
            move |mut e| {
                e.field = format!("{section}.{}", e.field);
                e
            }
        }
        self.herding.validate().map_err(prefix("herding"))?;
        self.train.validate().map_err(prefix("train"))?;
        let r = &self.run;
        let bad = |field: &str, value: String, expected: &'static str| InvalidParam { field: format!("run.{field}"), value, expected };
        if r.arenas == 0 || r.arenas > crate::msg::MAX_ARENAS {
            return Err(bad("arenas", r.arenas.to_string(), "1 ..= 64 arenas"));
        }
        if r.episodes == 0 {
            return Err(bad("episodes", r.episodes.to_string(), "at least 1"));
        }
        if r.substeps == 0 {
            return Err(bad("substeps", r.substeps.to_string(), "at least 1"));
        }
        if r.tick_deadline_ms == 0 {
            return Err(bad("tick_deadline_ms", r.tick_deadline_ms.to_string(), "at least 1"));
        }
        if r.mode == Mode::RealTime && !(r.rate_hz.is_finite() && r.rate_hz > 0.0 && r.rate_hz <= 10_000.0) {
            return Err(bad("rate_hz", r.rate_hz.to_string(), "a tick rate in (0, 10000] Hz"));
        }
        if !(r.kill_rate_hz.is_finite() && r.kill_rate_hz >= 0.0) {
            return Err(bad("kill_rate_hz", r.kill_rate_hz.to_string(), "a rate >= 0"));
        }
        if r.visibility == Visibility::Delta && r.training && self.train.network != agents::model::NetworkKind::Team {
            return Err(bad(
                "visibility",
                "\"delta\"".to_string(),
                "a leader that sees only what is within delta learns with network = \"team\" in [train] (this network needs every follower)",
            ));
        }
        let robots = self.herding.leaders + self.herding.followers;
        for (i, f) in self.faults.iter().enumerate() {
            let ok = f.target == "learner" || f.robot().is_some_and(|r| r < robots);
            if !ok {
                return Err(InvalidParam {
                    field: format!("faults[{i}].target"),
                    value: format!("{:?}", f.target),
                    expected: "robot:ID with ID < leaders + followers, or learner",
                });
            }
        }
        if r.trace_every == 0 {
            return Err(bad("trace_every", r.trace_every.to_string(), "at least 1"));
        }
        if r.record_every == 0 {
            return Err(bad("record_every", r.record_every.to_string(), "at least 1"));
        }
        if r.checkpoint_every == 0 {
            return Err(bad("checkpoint_every", r.checkpoint_every.to_string(), "at least 1"));
        }
        if self.run.training && self.herding.input_len() > crate::msg::MAX_INPUT {
            return Err(InvalidParam {
                field: "herding.followers".into(),
                value: self.herding.followers.to_string(),
                expected: "training needs 2 * (followers + leaders) <= 64 (the transition message's input size)",
            });
        }
        if robots > crate::msg::MAX_ROBOTS {
            return Err(InvalidParam {
                field: "herding.followers".into(),
                value: robots.to_string(),
                expected: "leaders + followers at most 1024",
            });
        }
        if let Some(h) = &self.hosts {
            h.validate(robots, self.herding.leaders, self.run.training)?;
        }
        Ok(())
    }

    /// The leaders' policy as a run of this scenario plays it: with `visibility = "delta"`
    /// each leader decides from its own view only (`agents::policy::decentralised`: the view is
    /// built first and is all the policy is given), else from the whole state.
    pub fn leader_policy(&self) -> Result<Box<dyn agents::policy::Policy + Send>, String> {
        match self.run.visibility {
            Visibility::Delta => agents::policy::decentralised(&self.run.policy, &self.herding),
            Visibility::Full => self.run.policy.build(&self.herding),
        }
    }

    /// The scenario as TOML, for the run folder.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# could not serialise the scenario: {e}\n"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_is_the_spec() {
        let s = Scenario::load(None).unwrap();
        assert_eq!(s.herding, HerdingParams::default());
        assert_eq!(s.train, TrainParams::default());
        assert_eq!(s, Scenario::default());
    }

    #[test]
    fn the_paper_scenarios_are_the_papers_protocol() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let paper = Scenario::load(Some(&dir.join("paper.toml"))).unwrap();
        assert_eq!((paper.herding, paper.train), (HerdingParams::default(), TrainParams::paper()));
        // each variant of the paper differs from it in its one field
        for (file, change) in [
            ("sorted.toml", TrainParams { sort_followers: true, ..TrainParams::paper() }),
            ("replay.toml", TrainParams { replay_capacity: 50_000, ..TrainParams::paper() }),
            ("bootstrapped.toml", TrainParams { target: agents::model::TargetKind::Bootstrapped, ..TrainParams::paper() }),
        ] {
            assert_eq!(Scenario::load(Some(&dir.join(file))).unwrap().train, change, "{file}");
        }
    }

    #[test]
    fn errors_name_the_field_and_value() {
        let cases = [
            ("[herding]\nfollowers = 0\n", "herding.followers"),
            ("[herding]\ndelta = -1.0\n", "herding.delta"),
            ("[herding]\nleader_start = { min = [2.5, 1.5], max = [3.5, 2.0] }\n", "herding.leader_start"),
            ("[train]\nepsilon = 1.5\n", "train.epsilon"),
            ("[run]\narenas = 0\n", "run.arenas"),
            ("[run]\npolicy = \"teleport\"\n", "unknown policy `teleport`"),
            ("[herding]\nfolowers = 3\n", "unknown field `folowers`"),
            ("[herding]\nfollowers = \"five\"\n", "line 2"),
        ];
        for (text, want) in cases {
            let e = Scenario::from_toml(text, "t.toml").unwrap_err().to_string();
            assert!(e.contains(want) && e.contains("t.toml"), "{text:?} gave {e}");
        }
        let e = Scenario::from_toml("[herding]\ndelta = -1.0\n", "t.toml").unwrap_err().to_string();
        assert!(e.contains("-1.0"), "{e}");
    }

    #[test]
    fn hosts_place_robots_by_id_and_by_count_and_refuse_what_cannot_be() {
        let text = "[hosts]\nlisten = [\"tcp/10.0.0.1:7447\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [1]\n[[hosts.remote]]\nname = \"c\"\ncount = 2\n";
        let s = Scenario::from_toml(text, "h.toml").unwrap();
        let h = s.hosts.as_ref().unwrap();
        // 6 robots: 1 on b, the two highest free ids on c
        assert_eq!(h.placement(6).unwrap(), [None, Some(0), None, None, Some(1), Some(1)]);
        assert_eq!(Scenario::from_toml(&s.to_toml(), "back").unwrap(), s, "round trip");
        assert!(!Scenario::default().to_toml().contains("hosts"), "no [hosts] unless asked");
        let cases = [
            ("[hosts]\nlisten = [\"10.0.0.1:7447\"]\n", "hosts.listen[0]"),
            ("[hosts]\n[[hosts.remote]]\nname = \"b\"\ncount = 1\n", "hosts.remote[0].endpoint"),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b c\"\ncount = 1\n", "hosts.remote[0].name"),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [6]\n", "hosts.remote[0].robots"),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 7\n", "hosts.remote[0].count"),
            (
                "[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [2]\n[[hosts.remote]]\nname = \"b\"\nrobots = [3]\n",
                "hosts.remote[1].name",
            ),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [2, 2]\n", "a robot on one host only"),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\nfoo = 1\n", "unknown field `foo`"),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\nhost_silence_ms = 300\n", "hosts.host_silence_ms"),
            ("[hosts]\nlisten = [\"tcp/a:1\"]\nsupervisor_silence_ms = 1\n", "hosts.supervisor_silence_ms"),
        ];
        for (text, want) in cases {
            let e = Scenario::from_toml(text, "h.toml").unwrap_err().to_string();
            assert!(e.contains(want), "{text:?} gave {e}");
        }
        // training keeps its leaders beside the learner
        let mut t = Scenario::from_toml("[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [0]\n", "t").unwrap();
        t.run.training = true;
        assert!(t.validate().unwrap_err().to_string().contains("leaders of a training run"));
    }

    #[test]
    fn round_trips_through_toml() {
        let mut s = Scenario::default();
        s.herding.followers = 7;
        s.run.policy = PolicySpec::Plan { depth: 2, hold: 4 };
        let back = Scenario::from_toml(&s.to_toml(), "x").unwrap();
        assert_eq!(back, s);
    }
}
