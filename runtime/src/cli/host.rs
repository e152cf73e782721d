//! `swarm host`: the agent of a robot host, from the `hosts` crate that the `swarm` binary
//! installs (`runtime::supervisor::remote`).

use super::CliError;
use crate::child::HostArgs;

/// `swarm host`.
pub fn host(a: HostArgs) -> Result<(), CliError> {
    match crate::supervisor::remote::plugin() {
        Some(p) => p.agent(a),
        None => Err(anyhow::anyhow!("this swarm binary is built without hosts (the cargo feature `hosts` of the swarm package)")),
    }
}
