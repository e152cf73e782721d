//! One swarm over several hosts, on zenoh: the host agent (`swarm host`, [`agent`]), the
//! relays that carry the tick between hosts ([`relay`]: one message per tick per direction per
//! host), the supervisor's side of the robot hosts ([`supervisor`]), the zenoh session
//! ([`session`]: explicit endpoints, no scouting, user/password authentication with the run's
//! secret) and what crosses the network ([`wire`]).
//!
//! Shared memory stays within each host: on a robot host the agent creates the run's
//! iceoryx2 namespace and the services its robots open, as the world does on its own host, so
//! that neither the world nor the robots know where a robot runs.
#![warn(missing_docs)]

pub mod agent;
pub mod bench;
pub mod credentials;
pub mod learning;
pub mod relay;
pub mod session;
pub mod supervisor;
pub mod wire;

use runtime::supervisor::remote::{Hosts, HostsPlugin, RemoteRun};

/// The zenoh implementation of the runtime's hosts.
pub struct Zenoh;

impl HostsPlugin for Zenoh {
    fn connect(&self, run: &RemoteRun) -> Result<Box<dyn Hosts>, String> {
        Ok(Box::new(supervisor::connect(run)?))
    }

    fn agent(&self, args: runtime::child::HostArgs) -> Result<(), anyhow::Error> {
        agent::agent(args)
    }

    fn credentials(&self, scenario: &runtime::scenario::Scenario, out: &std::path::Path) -> Result<(), anyhow::Error> {
        supervisor::make_credentials(scenario, out).map_err(anyhow::Error::msg)
    }

    fn bench(&self, args: runtime::supervisor::remote::HostsBench) -> Result<(), anyhow::Error> {
        bench::bench(args)
    }
}

/// The one instance the `swarm` binary installs.
pub static ZENOH: Zenoh = Zenoh;

/// Installs the hosts into the runtime (`swarm host`, and `[hosts]` in scenarios).
pub fn install() {
    runtime::supervisor::remote::install(&ZENOH);
}
