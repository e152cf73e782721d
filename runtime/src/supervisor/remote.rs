//! Robots on other hosts, as the supervisor sees them: the interface the `hosts` crate (zenoh)
//! implements and the `swarm` binary installs. The supervisor only ever starts, signals and
//! reaps remote robots through it; the world, the robots and the trace do not know where a
//! robot runs.

use crate::child::ChildArgs;
use crate::rundir::RunDir;
use crate::scenario::Scenario;
use std::path::PathBuf;
use std::process::ExitStatus;
use std::sync::OnceLock;
use std::time::Duration;

/// A run whose robots are spread over hosts, as handed to [`HostsPlugin::connect`].
#[derive(Debug, Clone)]
pub struct RemoteRun {
    /// The scenario (with its `[hosts]`).
    pub scenario: Scenario,
    /// The run folder on this host.
    pub dir: RunDir,
    /// The run's namespace tag and service prefix.
    pub tag: String,
    /// The service prefix (`swarm/<run>`).
    pub prefix: String,
    /// The scenario's credentials made ahead (`[hosts] credentials`); none: the hosts make a
    /// fresh set into the run folder's `hosts/`.
    pub credentials: Option<PathBuf>,
    /// How long to wait for the hosts to join.
    pub join_timeout: Duration,
    /// Where every robot runs: `None` here, `Some(k)` on `[[hosts.remote]]` number k.
    pub placement: Vec<Option<usize>>,
}

/// A process on another host.
pub trait RemoteChild {
    /// Its pid on its host.
    fn id(&self) -> u32;
    /// The host's name.
    fn host(&self) -> &str;
    /// How it ended, once its host said so (or once its host was lost).
    fn try_wait(&mut self) -> Option<ExitStatus>;
    /// Asks its host to send it `sig`.
    fn signal(&self, sig: i32);
    /// Its host does not answer (it counts as running, held still, until the host is back).
    fn lost(&self) -> bool;
}

/// The robot hosts of one run, connected.
pub trait Hosts {
    /// The host of robot `id` (`None`: this host).
    fn host_of(&self, id: usize) -> Option<usize>;
    /// Starts the world host's relay (the world's services exist).
    fn start_relay(&self) -> Result<(), String>;
    /// Starts robot `id` (`role` leader or follower) on its host with `args` (its run folder,
    /// namespace and prefix are the host's own).
    fn spawn(&self, role: &'static str, id: usize, args: &ChildArgs) -> Result<Box<dyn RemoteChild>, String>;
    /// What happened to the hosts since the last call (a host lost, back), for the events.
    fn news(&self) -> Vec<String>;
    /// The end of the run: every host stops what it still runs, hands over its robots'
    /// statistics and logs (written into `dir`) and leaves; the relay stops.
    fn finish(&self, dir: &RunDir);
}

/// What the `hosts` crate gives the runtime.
pub trait HostsPlugin: Sync {
    /// Connects the run's hosts (waits until each has joined) and hands them the run.
    fn connect(&self, run: &RemoteRun) -> Result<Box<dyn Hosts>, String>;
    /// `swarm host`: the host agent.
    fn agent(&self, args: crate::child::HostArgs) -> Result<(), anyhow::Error>;
    /// `swarm credentials`: the credentials of a scenario's hosts, made ahead into `out`.
    fn credentials(&self, scenario: &Scenario, out: &std::path::Path) -> Result<(), anyhow::Error>;
    /// `swarm bench hosts`.
    fn bench(&self, args: HostsBench) -> Result<(), anyhow::Error>;
}

/// The arguments of `swarm bench hosts`.
#[derive(Debug, Clone)]
pub struct HostsBench {
    /// Ticks per measured configuration.
    pub ticks: usize,
    /// Interleaved runs of each configuration of 1 + 5 robots.
    pub repeats: usize,
    /// The ping side of the raw round trip (internal), listening on this endpoint.
    pub ping: Option<String>,
    /// The pong side (internal), connecting to this endpoint.
    pub pong: Option<String>,
    /// The round trip's credentials folder (internal).
    pub secret: Option<PathBuf>,
    /// The round trip's bytes out and back, `OUT:BACK` (internal).
    pub sizes: Option<String>,
}

static PLUGIN: OnceLock<&'static dyn HostsPlugin> = OnceLock::new();

/// Installs the hosts' implementation (the `swarm` binary does, when built with them).
pub fn install(p: &'static dyn HostsPlugin) {
    let _ = PLUGIN.set(p);
}

/// The installed implementation, if any.
pub fn plugin() -> Option<&'static dyn HostsPlugin> {
    PLUGIN.get().copied()
}
