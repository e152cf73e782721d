//! `swarm host`: the agent of a robot host, and `swarm credentials`: its identity made ahead;
//! both from the `hosts` crate that the `swarm` binary installs (`runtime::supervisor::remote`).

use super::{CliError, ScenarioArg};
use crate::child::HostArgs;
use crate::supervisor::remote::{plugin, HostsPlugin};

fn hosts() -> Result<&'static dyn HostsPlugin, CliError> {
    plugin().ok_or_else(|| anyhow::anyhow!("this swarm binary is built without hosts (the cargo feature `hosts` of the swarm package)"))
}

/// `swarm host`.
pub fn host(a: HostArgs) -> Result<(), CliError> {
    hosts()?.agent(a)
}

/// `swarm credentials`: the arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct CredentialsArgs {
    /// The scenario whose `[[hosts.remote]]` the credentials are for.
    #[command(flatten)]
    pub scenario: ScenarioArg,
    /// The folder to make: `supervisor.json` (the scenario's `[hosts] credentials` names the
    /// folder) and one `<name>.json` per robot host (its agent's `--secret`).
    #[arg(long, value_name = "DIR")]
    pub out: std::path::PathBuf,
}

/// `swarm credentials`.
pub fn credentials(a: CredentialsArgs) -> Result<(), CliError> {
    let s = a.scenario.read()?.check()?;
    if s.hosts.as_ref().is_none_or(|h| h.remote.is_empty()) {
        return Err(anyhow::anyhow!("the scenario has no [[hosts.remote]]: there are no hosts to make credentials for"));
    }
    hosts()?.credentials(&s, &a.out)
}
