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

pub mod fields;
mod hosts;
mod reference;

pub use fields::InvalidField;
pub use hosts::{HostsParams, RemoteHost, Transport};
pub use reference::reference;

use agents::model::{HerdingParams, TrainParams};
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

/// How a robot moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kinematics {
    /// At its commanded velocity in any direction: the model's points or rapier's discs
    /// (`engine` says which).
    Holonomic,
    /// The Robotarium's GRITSbot: a unicycle at the testbed's time step, its wheel limits, the
    /// near-identity map and barrier certificates, a waypoint phase before every episode
    /// (the `robotarium` crate); `engine`, `collisions` and `substeps` do not apply.
    Unicycle,
}

/// How the GRITSbots' barrier certificate is solved (`robotarium::barrier::Precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Certificate {
    /// As the Robotarium's simulator `rps` solves it: the whole QP every iteration, stopped at
    /// cvxopt's loose gap, which leaves robots near walls and each other a gentle push apart.
    Rps,
    /// The QP's optimum (1e-8), solved only when a constraint would be broken.
    Exact,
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
    /// Rapier's solver iterations per substep for discs (0: rapier's own, 4; points take 1).
    pub solver_iterations: u32,
    /// How long the world waits for a tick's commands before it holds the late robots still.
    pub tick_deadline_ms: u64,
    /// Episodes between learner checkpoints.
    pub checkpoint_every: usize,
    /// The world's integrator.
    pub engine: Engine,
    /// How a robot moves: holonomic (points or discs, as `engine` says) or as a GRITSbot.
    pub kinematics: Kinematics,
    /// How far apart the barrier certificate keeps the GRITSbots' controlled points, metres
    /// (unicycle world and the exported script): the Robotarium's 0.17 m, or more (0.21 m keeps
    /// their centres 0.11 m apart however they face).
    pub safety_radius: f64,
    /// How the unicycle world solves the barrier certificate: as `rps` does (the default: what
    /// the testbed runs), or exactly.
    pub certificate: Certificate,
    /// The integrator `swarm train` plays and validates in (its `--engine` overrides it):
    /// the default protocol takes some 15 times as long in rapier discs as in the ideal model on
    /// two cores, the 2-leader team's recipe in its coarser discs at most 2 times (`swarm bench
    /// train`).
    pub train_engine: Engine,
    /// The substeps per tick `swarm train` plays and validates at in rapier (0: `substeps`): a
    /// coarser world to train in than the one the robots run in.
    pub train_substeps: u32,
    /// The solver iterations `swarm train` plays and validates at in rapier (0:
    /// `solver_iterations`).
    pub train_solver_iterations: u32,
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
            solver_iterations: 0,
            tick_deadline_ms: 2000,
            checkpoint_every: 500,
            engine: Engine::Rapier,
            kinematics: Kinematics::Holonomic,
            safety_radius: 0.17,
            certificate: Certificate::Rps,
            train_engine: Engine::Ideal,
            train_substeps: 0,
            train_solver_iterations: 0,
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

impl Scenario {
    /// The GRITSbot world's constants: the Robotarium's, with the scenario's safety radius and
    /// certificate.
    pub fn unicycle(&self) -> robotarium::UnicycleConfig {
        let precision = match self.run.certificate {
            Certificate::Rps => robotarium::barrier::Precision::Rps,
            Certificate::Exact => robotarium::barrier::Precision::Exact,
        };
        robotarium::UnicycleConfig { safety_radius: self.run.safety_radius, precision, ..Default::default() }
    }

    /// The world of arena `arena` in round `round` (episode round x arenas + arena): the
    /// scenario's herding, with that episode's anchor when it draws one per episode (the same
    /// stream its start comes from). The world, every robot and the recorder derive it from
    /// the round of the state they receive, so none can disagree.
    pub fn episode_world(&self, round: u64, arena: usize) -> std::borrow::Cow<'_, agents::model::HerdingParams> {
        let starts = if self.run.training { agents::model::Stream::TrainInit } else { agents::model::Stream::EvalInit };
        self.herding.episode(starts, self.seed, round * self.run.arenas as u64 + arena as u64)
    }

    /// The builder of this scenario's arenas (its engine, collisions and substeps; a training's
    /// own substeps and solver iterations when `run.training` is set): the world process steps
    /// them, and in process `swarm eval`, `swarm rollout`, in-process training and the learner's
    /// validations play in them, so that every figure is of the world it names.
    pub fn worlds(&self) -> agents::model::Worlds {
        self.worlds_for(self.run.training)
    }

    /// The arenas the robots run in outside training (`run.substeps`, `run.solver_iterations`),
    /// even for a training's scenario: where `swarm train` evaluates what it trained.
    pub fn run_worlds(&self) -> agents::model::Worlds {
        self.worlds_for(false)
    }

    fn worlds_for(&self, training: bool) -> agents::model::Worlds {
        if self.run.kinematics == Kinematics::Unicycle {
            return robotarium::unicycle_worlds(self.unicycle());
        }
        match self.run.engine {
            Engine::Rapier => physics::rapier_worlds(self.physics(training)),
            Engine::Ideal => agents::model::Worlds::points(),
        }
    }

    /// The rapier world's configuration, a training's (`run.train_substeps`,
    /// `run.train_solver_iterations` where not 0) or the run's.
    pub fn physics(&self, training: bool) -> physics::PhysicsConfig {
        let r = &self.run;
        let or = |train: u32, run: u32| if training && train > 0 { train } else { run };
        physics::PhysicsConfig {
            collisions: r.collisions,
            substeps: or(r.train_substeps, r.substeps),
            solver_iterations: or(r.train_solver_iterations, r.solver_iterations),
        }
    }

    /// True when a tick of [`Scenario::worlds`] costs more than a thread's hand-off (rapier's
    /// discs, unicycles), so that a tick's arenas are worth stepping on threads.
    pub fn worlds_are_heavy(&self) -> bool {
        self.run.kinematics == Kinematics::Unicycle || self.run.engine == Engine::Rapier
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
    Invalid(String, InvalidField),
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

/// A scenario as read, before it is validated: a command applies its flags to `scenario`, then
/// validates it once ([`Draft::check`]).
#[derive(Debug, Clone)]
pub struct Draft {
    /// The scenario, not yet validated.
    pub scenario: Scenario,
    /// Where it came from, for errors.
    pub source: String,
    /// The fields its text writes.
    written: toml::Table,
}

impl Draft {
    /// True when the scenario's text writes the field at `path` (`run.engine`).
    pub fn writes(&self, path: &str) -> bool {
        let mut parts = path.split('.');
        let Some(first) = parts.next() else { return false };
        let mut v = self.written.get(first);
        for p in parts {
            v = v.and_then(|x| x.get(p));
        }
        v.is_some()
    }

    /// The scenario, validated.
    pub fn check(self) -> Result<Scenario, ScenarioError> {
        self.scenario.validate().map_err(|e| ScenarioError::Invalid(self.source, e))?;
        Ok(self.scenario)
    }
}

impl Scenario {
    /// Parses and validates a scenario; `source` names it in errors.
    pub fn from_toml(text: &str, source: &str) -> Result<Self, ScenarioError> {
        Self::draft_of(text, source)?.check()
    }

    /// Parses a scenario without validating it.
    pub fn draft_of(text: &str, source: &str) -> Result<Draft, ScenarioError> {
        let parse = |e: toml::de::Error| ScenarioError::Parse(source.into(), e.to_string());
        let written: toml::Table = toml::from_str(text).map_err(parse)?;
        let scenario: Scenario = toml::from_str(text).map_err(parse)?;
        Ok(Draft { scenario, source: source.into(), written })
    }

    /// Reads a scenario file, or the embedded default when `path` is `None`, without
    /// validating it.
    pub fn draft(path: Option<&Path>) -> Result<Draft, ScenarioError> {
        match path {
            None => Self::draft_of(DEFAULT_SCENARIO, "(embedded default)"),
            Some(p) => {
                let name = p.display().to_string();
                let text = std::fs::read_to_string(p).map_err(|e| ScenarioError::Read(name.clone(), e))?;
                Self::draft_of(&text, &name)
            }
        }
    }

    /// Reads and validates a scenario file, or the embedded default when `path` is `None`.
    pub fn load(path: Option<&Path>) -> Result<Self, ScenarioError> {
        Self::draft(path)?.check()
    }

    /// Checks every field: the ranges of the table of fields ([`fields::check`]), then the
    /// rules between fields; the error names the field as `section.field`.
    pub fn validate(&self) -> Result<(), InvalidField> {
        fields::check(self)?;
        fn prefix(section: &'static str) -> impl Fn(agents::model::InvalidParam) -> InvalidField {
            move |e| InvalidField { field: format!("{section}.{}", e.field), ..e.into() }
        }
        self.herding.validate().map_err(prefix("herding"))?;
        self.train.validate().map_err(prefix("train"))?;
        let invalid = |field: &str, value: String, expected: &str| InvalidField { field: field.into(), value, expected: expected.into() };
        if self.train.hindsight > 0 && !self.herding.goal_conditioned() {
            return Err(invalid(
                "train.hindsight",
                self.train.hindsight.to_string(),
                "0: relabelling needs an anchor per episode (herding.anchor_region)",
            ));
        }
        // the search bound plays one leader
        for (field, value, what) in [
            ("train.demonstrations", self.train.demonstrations, "the search bound demonstrates"),
            ("train.advice_every", self.train.advice_every, "the search bound advises"),
            ("train.lookahead_hold", self.train.lookahead_hold, "the lookahead plays"),
        ] {
            if value > 0 && self.herding.leaders != 1 {
                return Err(invalid(field, value.to_string(), &format!("0: {what} one leader (herding.leaders = 1)")));
            }
        }
        if self.run.visibility == Visibility::Delta && self.run.training && self.train.network != agents::model::NetworkKind::Team {
            return Err(invalid(
                "run.visibility",
                "\"delta\"".to_string(),
                "a leader that sees only what is within delta learns with network = \"team\" in [train] (this network needs every follower)",
            ));
        }
        let robots = self.herding.leaders + self.herding.followers;
        for (i, f) in self.faults.iter().enumerate() {
            if !(f.target == "learner" || f.robot().is_some_and(|r| r < robots)) {
                return Err(invalid(
                    &format!("faults[{i}].target"),
                    format!("{:?}", f.target),
                    "robot:ID with ID < leaders + followers, or learner",
                ));
            }
        }
        if self.run.training && self.herding.input_len() > crate::msg::MAX_INPUT {
            return Err(invalid(
                "herding.followers",
                self.herding.followers.to_string(),
                "training needs 2 * (followers + leaders) <= 64 (the transition message's input size)",
            ));
        }
        if self.run.kinematics == Kinematics::Unicycle && robots > robotarium::MAX_ROBOTS {
            return Err(invalid(
                "run.kinematics",
                "\"unicycle\"".to_string(),
                &format!("at most {} robots, as the Robotarium holds (this scenario has {robots})", robotarium::MAX_ROBOTS),
            ));
        }
        if robots > crate::msg::MAX_ROBOTS {
            return Err(invalid("herding.followers", robots.to_string(), "leaders + followers at most 1024"));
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
            Visibility::Delta => agents::policy::decentralised(&self.run.policy, &self.herding, &self.train),
            Visibility::Full => self.run.policy.build(&self.herding, &self.train),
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
    fn the_embedded_default_is_the_default_scenario() {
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
    fn a_training_plays_at_its_own_substeps_and_the_run_at_the_runs() {
        let mut s = Scenario::default();
        assert_eq!((s.physics(true), s.physics(false)), (physics::PhysicsConfig::default(), physics::PhysicsConfig::default()));
        s.run.train_substeps = 4;
        s.run.train_solver_iterations = 1;
        let train = s.physics(true);
        assert_eq!((train.substeps, train.solver_iterations, train.collisions), (4, 1, true));
        assert_eq!(s.physics(false), physics::PhysicsConfig::default());
        s.run.training = true;
        assert_eq!(
            (s.worlds().name().to_string(), s.run_worlds().name().to_string()),
            (rapier_name(train), rapier_name(physics::PhysicsConfig::default()))
        );
        // the run's own solver iterations carry over to a training that does not set its own
        s.run.train_solver_iterations = 0;
        s.run.solver_iterations = 2;
        assert_eq!((s.physics(true).solver_iterations, s.physics(false).solver_iterations), (2, 2));
    }

    fn rapier_name(c: physics::PhysicsConfig) -> String {
        physics::rapier_worlds(c).name().to_string()
    }

    #[test]
    fn errors_name_the_field_and_value() {
        let cases = [
            ("[herding]\nfollowers = 0\n", "herding.followers"),
            ("[train]\nhindsight = 1\n", "train.hindsight"),
            ("[herding]\nleaders = 2\n[train]\ndemonstrations = 10\n", "train.demonstrations"),
            ("[train]\ndemonstration_share = 1.5\n", "train.demonstration_share"),
            ("[train]\nadvice_every = 4\n", "train.advice_every"),
            ("[herding]\ndelta = -1.0\n", "herding.delta"),
            ("[herding]\nleader_start = { min = [2.5, 1.5], max = [3.5, 2.0] }\n", "herding.leader_start"),
            ("[train]\nepsilon = 1.5\n", "train.epsilon"),
            ("[train]\nexplore_hold = 0\n", "train.explore_hold"),
            ("[herding]\nleaders = 2\n[train]\nlookahead_hold = 5\n", "train.lookahead_hold"),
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
        let text = "[hosts]\nlisten = [\"quic/10.0.0.1:7447\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [1]\n[[hosts.remote]]\nname = \"c\"\ncount = 2\n";
        let s = Scenario::from_toml(text, "h.toml").unwrap();
        let h = s.hosts.as_ref().unwrap();
        // 6 robots: 1 on b, the two highest free ids on c
        assert_eq!(h.placement(6).unwrap(), [None, Some(0), None, None, Some(1), Some(1)]);
        assert_eq!(Scenario::from_toml(&s.to_toml(), "back").unwrap(), s, "round trip");
        assert!(!Scenario::default().to_toml().contains("hosts"), "no [hosts] unless asked");
        let cases = [
            ("[hosts]\nlisten = [\"10.0.0.1:7447\"]\n", "hosts.listen[0]"),
            ("[hosts]\n[[hosts.remote]]\nname = \"b\"\ncount = 1\n", "hosts.remote[0].endpoint"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"b c\"\ncount = 1\n", "hosts.remote[0].name"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [6]\n", "hosts.remote[0].robots"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 7\n", "hosts.remote[0].count"),
            (
                "[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [2]\n[[hosts.remote]]\nname = \"b\"\nrobots = [3]\n",
                "hosts.remote[1].name",
            ),
            ("[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [2, 2]\n", "a robot on one host only"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\nfoo = 1\n", "unknown field `foo`"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\nhost_silence_ms = 300\n", "hosts.host_silence_ms"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\nsupervisor_silence_ms = 1\n", "hosts.supervisor_silence_ms"),
            // plain TCP only when asked for by name, and then only hosts that connect
            ("[hosts]\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 1\n", "a zenoh QUIC endpoint"),
            ("[hosts]\ntransport = \"tls\"\nlisten = [\"quic/a:1\"]\n", "a zenoh TLS endpoint"),
            ("[hosts]\ntransport = \"tcp\"\nlisten = [\"tls/a:1\"]\n", "a zenoh TCP endpoint"),
            (
                "[hosts]\ntransport = \"tcp\"\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 1\nendpoint = \"tcp/b:2\"\n",
                "no endpoint over plain TCP",
            ),
            ("[hosts]\ntransport = \"udp\"\n", "unknown variant `udp`, expected one of `quic`, `tls`, `tcp`"),
            ("[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"supervisor\"\ncount = 1\n", "hosts.remote[0].name"),
        ];
        for (text, want) in cases {
            let e = Scenario::from_toml(text, "h.toml").unwrap_err().to_string();
            assert!(e.contains(want), "{text:?} gave {e}");
        }
        // over TLS training keeps its leaders beside the learner; over QUIC they may go
        let mut t = Scenario::from_toml(
            "[hosts]\ntransport = \"tls\"\nlisten = [\"tls/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [0]\n",
            "t",
        )
        .unwrap();
        t.run.training = true;
        assert!(t.validate().unwrap_err().to_string().contains("leaders of a training run on the learner's host over TLS"));
        let mut q = Scenario::from_toml("[hosts]\nlisten = [\"quic/a:1\"]\n[[hosts.remote]]\nname = \"b\"\nrobots = [0]\n", "t").unwrap();
        q.run.training = true;
        assert!(q.validate().is_ok(), "{:?}", q.validate());
        let tcp = "[hosts]\ntransport = \"tcp\"\nlisten = [\"tcp/a:1\"]\n[[hosts.remote]]\nname = \"b\"\ncount = 1\n";
        assert_eq!(Scenario::from_toml(tcp, "t").unwrap().hosts.unwrap().transport, Transport::Tcp);
        assert_eq!(Scenario::from_toml(text, "t").unwrap().hosts.unwrap().transport, Transport::Quic, "QUIC unless told");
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
