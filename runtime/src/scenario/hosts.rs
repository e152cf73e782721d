//! `[hosts]` of a scenario: the robot hosts a run spreads its robots over, where each robot
//! runs, and the checks of names, endpoints and that placement.

use agents::model::InvalidParam;
use serde::{Deserialize, Serialize};

/// `[hosts]`: the hosts a run's robots run on beside the world's own. The world, the
/// supervisor, the recorder and the learner run on the host of the supervisor; each robot host
/// runs `swarm host` (the host agent) and the robots placed on it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HostsParams {
    /// The zenoh endpoints (`quic/ADDRESS:PORT`; `tls/` or `tcp/` when `transport` says so) this
    /// host listens on for agents started with `swarm host --connect`; nothing else is bound.
    pub listen: Vec<String>,
    /// What carries the bytes between hosts: QUIC with the run's own certificates (the
    /// default), TLS over TCP with the same, or plain TCP when asked for by name.
    pub transport: Transport,
    /// A folder of credentials made ahead (`swarm credentials`), for agents that listen and so
    /// were started before the run; without it the supervisor makes a fresh set into the run
    /// folder (`hosts/`).
    pub credentials: Option<std::path::PathBuf>,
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

/// What carries the bytes between hosts (`[hosts] transport`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// QUIC (TLS 1.3 over UDP): every link encrypted, both ends proving their name with a
    /// certificate of the run's own authority.
    #[default]
    Quic,
    /// TLS over TCP with the same certificates. zenoh 1.10.2's TLS link reads and writes one
    /// rustls connection from two threads at once: under heavy CPU load a write can fail, the
    /// link is closed and opened again, and the messages on it are lost (`docs/hosts.md`).
    Tls,
    /// Plain TCP: names proven by password, every byte in the clear; only for hosts that
    /// connect to the supervisor (over plain TCP it cannot tell who answers at an endpoint).
    Tcp,
}

impl Transport {
    /// The zenoh locator scheme of its endpoints.
    pub fn scheme(self) -> &'static str {
        match self {
            Transport::Quic => "quic",
            Transport::Tls => "tls",
            Transport::Tcp => "tcp",
        }
    }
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
        let scheme = self.transport.scheme();
        let expected: &'static str = match self.transport {
            Transport::Quic => {
                "a zenoh QUIC endpoint quic/ADDRESS:PORT (or hosts.transport = \"tls\" or \"tcp\" and tls/ or tcp/ADDRESS:PORT)"
            }
            Transport::Tls => "a zenoh TLS endpoint tls/ADDRESS:PORT (hosts.transport = \"tls\")",
            Transport::Tcp => "a zenoh TCP endpoint tcp/ADDRESS:PORT (hosts.transport = \"tcp\")",
        };
        let endpoint_ok = |e: &str| {
            e.strip_prefix(scheme)
                .and_then(|a| a.strip_prefix('/'))
                .and_then(|a| a.rsplit_once(':'))
                .is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok())
        };
        // (the silences' range, 0 or at least 400 ms, is in the table of fields: the hosts speak
        // every 200 ms, and a silence shorter than two of those is no silence)
        for (i, e) in self.listen.iter().enumerate() {
            if !endpoint_ok(e) {
                return Err(bad(format!("hosts.listen[{i}]"), format!("{e:?}"), expected));
            }
        }
        for (k, h) in self.remote.iter().enumerate() {
            let name_ok =
                !h.name.is_empty() && h.name.len() <= 64 && h.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
            if !name_ok || h.name == "supervisor" {
                return Err(bad(
                    format!("hosts.remote[{k}].name"),
                    format!("{:?}", h.name),
                    "letters, digits, - and _ (at most 64), not \"supervisor\"",
                ));
            }
            if self.remote[..k].iter().any(|o| o.name == h.name) {
                return Err(bad(format!("hosts.remote[{k}].name"), format!("{:?}", h.name), "a name used once"));
            }
            match &h.endpoint {
                Some(e) if !endpoint_ok(e) => return Err(bad(format!("hosts.remote[{k}].endpoint"), format!("{e:?}"), expected)),
                Some(e) if self.transport == Transport::Tcp => return Err(bad(
                    format!("hosts.remote[{k}].endpoint"),
                    format!("{e:?}"),
                    "no endpoint over plain TCP: the supervisor cannot tell who answers there (use QUIC or TLS, or let the host connect)",
                )),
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
        // a training tick waits for every leader, and its transitions go with the ticks: over a
        // link zenoh closes under load (its TLS link, docs/hosts.md) they would be lost
        if training && self.transport == Transport::Tls {
            if let Some(r) = (0..leaders.min(robots)).find(|&r| at[r].is_some()) {
                return Err(bad(
                    "hosts.remote".into(),
                    format!("leader {r}"),
                    "leaders of a training run on the learner's host over TLS (hosts.transport = \"quic\", the default, or \"tcp\" for a leader on another host)",
                ));
            }
        }
        Ok(())
    }
}
