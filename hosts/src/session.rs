//! The zenoh session of a host: peer mode, no multicast or gossip scouting (only the endpoints
//! given), TLS (or QUIC) with the run's own certificates on both ends of every link (or plain TCP when the
//! scenario asks for it), each host's own name and password (zenoh's `transport/auth/usrpwd`),
//! access control by the name a peer proved, a bound on every message; and the key
//! expressions of a run.

use crate::credentials::{Credentials, DictionaryFile, Link, SUPERVISOR};
use std::path::Path;
use zenoh::Wait;

/// The key of the states the world's host sends to every robot host.
pub const STATE_KEY: &str = "swarm/state";

/// The key of the command batches of robot host `host`.
pub fn cmd_key(host: &str) -> String {
    format!("swarm/cmd/{host}")
}

/// The key of the supervisor's messages to `host`.
pub fn ctl_key(host: &str) -> String {
    format!("swarm/ctl/{host}")
}

/// The key of `host`'s messages to the supervisor.
pub fn report_key(host: &str) -> String {
    format!("swarm/report/{host}")
}

/// The key of the transitions of robot host `host`'s leaders, to the learner.
pub fn learn_key(host: &str) -> String {
    format!("swarm/learn/{host}")
}

/// Every host's transitions key.
pub const LEARN_KEYS: &str = "swarm/learn/*";

/// The key of the learner's weights, to every robot host with leaders.
pub const WEIGHTS_KEY: &str = "swarm/weights";

/// Every host's report key.
pub const REPORT_KEYS: &str = "swarm/report/*";

/// The most bytes one message between hosts may have (zenoh's reassembly of a fragmented
/// message stops there): a state or a command batch of the largest run, a report.
pub const MAX_MESSAGE: usize = 8 << 20;

/// The most bytes one report of a host may have (a file goes in chunks of [`FILE_CHUNK`]).
pub const MAX_REPORT: usize = 1 << 20;

/// The bytes of a file a host hands over per message.
pub const FILE_CHUNK: usize = 256 << 10;

/// A session's endpoints.
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    /// Bound, and nothing else.
    pub listen: Vec<String>,
    /// Connected to (retried until `connect_timeout_ms`).
    pub connect: Vec<String>,
    /// How long opening waits for the `connect` endpoints, ms.
    pub connect_timeout_ms: u64,
    /// How long a message may wait for room in a peer's queue before that peer's link is
    /// closed (a peer that stops reading holds nobody up longer), ms; 0: zenoh's 5 s.
    pub stall_ms: u64,
}

/// Who a session is in the run, for its access control.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// The supervisor: it lets each robot host publish only its own reports and command
    /// batches, and subscribe only to the state and its own control messages.
    Supervisor,
    /// A robot host: it takes messages from the supervisor only.
    Host,
}

fn json<T: serde::Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// The access control of a session (zenoh's `access_control`): everything denied but what its
/// role allows, each peer known by the name it proved (the common name of its certificate over
/// QUIC and TLS, its user name over plain TCP).
pub fn access_control(c: &Credentials, role: Role) -> serde_json::Value {
    use serde_json::json;
    let subject = |name: &str| match (c.link, role) {
        (Link::Quic | Link::Tls, _) => json!({ "id": name, "cert_common_names": [name] }),
        (Link::Tcp, Role::Supervisor) => json!({ "id": name, "usernames": [name] }),
        // over plain TCP a robot host only connects (the supervisor proves nothing to the one
        // who opens the link): its one peer is whoever answers at the endpoint it dialled
        (Link::Tcp, Role::Host) => json!({ "id": name, "link_protocols": ["tcp"] }),
    };
    let rule = |id: String, messages: &[&str], flow: &str, keys: Vec<String>| json!({ "id": id, "messages": messages, "flows": [flow], "key_exprs": keys, "permission": "allow" });
    let (mut rules, mut subjects, mut policies) = (vec![], vec![], vec![]);
    // what goes out to a peer this session lets in is this session's own, whatever its key
    rules.push(rule("out".into(), &["put", "declare_subscriber"], "egress", vec!["swarm/**".into()]));
    match role {
        Role::Supervisor => {
            for h in c.hosts() {
                rules.push(rule(format!("{h}-puts"), &["put"], "ingress", vec![report_key(h), cmd_key(h), learn_key(h)]));
                rules.push(rule(
                    format!("{h}-subscribes"),
                    &["declare_subscriber"],
                    "ingress",
                    vec![STATE_KEY.into(), ctl_key(h), WEIGHTS_KEY.into()],
                ));
                subjects.push(subject(h));
                policies.push(json!({ "rules": ["out", format!("{h}-puts"), format!("{h}-subscribes")], "subjects": [h] }));
            }
        }
        Role::Host => {
            rules.push(rule("supervisor-puts".into(), &["put"], "ingress", vec![STATE_KEY.into(), ctl_key(&c.name), WEIGHTS_KEY.into()]));
            rules.push(rule("supervisor-subscribes".into(), &["declare_subscriber"], "ingress", vec!["swarm/**".into()]));
            subjects.push(subject(SUPERVISOR));
            policies.push(json!({ "rules": ["out", "supervisor-puts", "supervisor-subscribes"], "subjects": [SUPERVISOR] }));
        }
    }
    json!({ "enabled": true, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies })
}

/// The zenoh configuration of a session: peer mode, the endpoints, no scouting; the name and
/// password of `c` (and the dictionary of those it lets in, `dictionary`); over QUIC and TLS the run's
/// authority, this session's certificate and key, on both ends of every link; the access
/// control of `role`; a bound on every message.
pub fn config(ends: &Endpoints, c: &Credentials, dictionary: &Path, role: Role) -> Result<zenoh::Config, String> {
    let scheme = c.link.scheme();
    for e in ends.listen.iter().chain(&ends.connect) {
        if !e.starts_with(&format!("{scheme}/")) {
            return Err(match c.link {
                Link::Quic => format!("the endpoint {e} is not QUIC: the run's hosts speak QUIC (quic/ADDRESS:PORT)"),
                Link::Tls => format!("the endpoint {e} is not TLS: the run's hosts speak TLS (tls/ADDRESS:PORT)"),
                Link::Tcp => format!("the endpoint {e} is not plain TCP: the run's hosts speak plain TCP (tcp/ADDRESS:PORT)"),
            });
        }
    }
    let mut cfg = zenoh::Config::default();
    let mut set = |key: &str, value: String| cfg.insert_json5(key, &value).map_err(|e| format!("zenoh configuration {key}: {e}"));
    set("mode", json("peer"))?;
    set("listen/endpoints", json(&ends.listen))?;
    set("connect/endpoints", json(&ends.connect))?;
    set("connect/timeout_ms", ends.connect_timeout_ms.to_string())?;
    set("connect/exit_on_failure", "true".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set("transport/auth/usrpwd/user", json(&c.name))?;
    set("transport/auth/usrpwd/password", json(&c.password))?;
    let dict = dictionary.to_str().ok_or_else(|| format!("the dictionary's path {} is not UTF-8", dictionary.display()))?;
    set("transport/auth/usrpwd/dictionary_file", json(dict))?;
    if let Some(t) = &c.tls {
        set("transport/link/tls/root_ca_certificate_base64", json(&Credentials::base64(&t.ca)))?;
        set("transport/link/tls/listen_certificate_base64", json(&Credentials::base64(&t.certificate)))?;
        set("transport/link/tls/listen_private_key_base64", json(&Credentials::base64(&t.key)))?;
        set("transport/link/tls/connect_certificate_base64", json(&Credentials::base64(&t.certificate)))?;
        set("transport/link/tls/connect_private_key_base64", json(&Credentials::base64(&t.key)))?;
        set("transport/link/tls/enable_mtls", "true".into())?;
        // a peer is who its certificate of the run's authority names, at whatever address
        set("transport/link/tls/verify_name_on_connect", "false".into())?;
    }
    set("access_control", access_control(c, role).to_string())?;
    set("transport/link/rx/max_message_size", MAX_MESSAGE.to_string())?;
    if ends.stall_ms > 0 {
        set("transport/link/tx/queue/congestion_control/block/wait_before_close", (ends.stall_ms * 1000).to_string())?;
    }
    if role == Role::Supervisor {
        let filter = serde_json::json!([{
            "id": "reports",
            "messages": ["put"],
            "flows": ["ingress"],
            "key_exprs": [REPORT_KEYS],
            "size_limit": MAX_REPORT,
        }]);
        set("low_pass_filter", filter.to_string())?;
    }
    // zenoh's low-latency transport (no QoS queues, no fragmentation: every message must fit
    // one 64 KiB batch), when every host of the run asks for it; over plain TCP only: over TLS
    // a tick's batch of the low-latency test went missing once in 640 ticks (zenoh 1.10.2), and
    // QUIC was not tried with it
    if low_latency() {
        if c.link != Link::Tcp {
            return Err(format!(
                "SWARM_ZENOH_LOWLATENCY=1 works over plain TCP only ([hosts] transport = \"tcp\"), not over {}",
                c.link.scheme()
            ));
        }
        set("transport/unicast/lowlatency", "true".into())?;
        set("transport/unicast/qos/enabled", "false".into())?;
    }
    // zenoh's own tracing and admin space stay out of the run
    set("adminspace/enabled", "false".into())?;
    Ok(cfg)
}

/// Opens the session of `c` in `role` at `ends`: its dictionary is written for zenoh to read
/// at opening and removed after.
pub fn open_as(ends: &Endpoints, c: &Credentials, role: Role) -> Result<zenoh::Session, String> {
    let dict = DictionaryFile::new(c)?;
    let cfg = config(ends, c, dict.path(), role)?;
    open(cfg)
}

/// True when this process asks for zenoh's low-latency transport (`SWARM_ZENOH_LOWLATENCY=1`).
pub fn low_latency() -> bool {
    std::env::var("SWARM_ZENOH_LOWLATENCY").is_ok_and(|v| v == "1")
}

/// The most bytes one message may have on the low-latency transport: its one batch of 64 KiB
/// less room for zenoh's framing.
pub const LOW_LATENCY_MAX_MESSAGE: usize = 65_000;

/// Why a run's state does not fit the low-latency transport (`state`: its bytes). A command
/// batch that would not is sent in parts by the robot host's relay.
pub fn fits_low_latency(state: usize) -> Result<(), String> {
    if state > LOW_LATENCY_MAX_MESSAGE {
        return Err(format!(
            "a state of this run is {state} bytes, more than zenoh's low-latency transport carries in one message \
             ({LOW_LATENCY_MAX_MESSAGE}); unset SWARM_ZENOH_LOWLATENCY or run fewer robots or arenas"
        ));
    }
    Ok(())
}

/// A publisher of the tick's messages on `key`: reliable, blocking rather than dropping when
/// the link is congested, `express` (not held back to be batched), at the real-time priority.
pub fn tick_publisher(session: &zenoh::Session, key: String) -> Result<zenoh::pubsub::Publisher<'static>, String> {
    session
        .declare_publisher(key.clone())
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .priority(zenoh::qos::Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| format!("cannot declare the publisher of {key}: {e}"))
}

/// Opens a session with `config`.
pub fn open(config: zenoh::Config) -> Result<zenoh::Session, String> {
    zenoh::open(config).wait().map_err(|e| format!("cannot open the zenoh session: {e}"))
}

/// Closes `session`, waiting at most `within`: over QUIC a peer that went away without a word
/// answers nothing (no reset, as over TCP), and zenoh's close would wait its own 10 s for it.
/// The process is about to end; what the close did not finish ends with it.
pub fn close_within(session: &zenoh::Session, within: std::time::Duration) {
    let (tx, rx) = std::sync::mpsc::channel();
    let s = session.clone();
    let closing = std::thread::Builder::new().name("zenoh-close".into()).spawn(move || {
        let _ = s.close().wait();
        let _ = tx.send(());
    });
    if let Ok(t) = closing {
        if rx.recv_timeout(within).is_ok() {
            let _ = t.join();
        } else {
            tracing::debug!("zenoh: the session did not close within {within:?}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_beyond_the_low_latency_transports_batch_is_refused() {
        assert!(fits_low_latency(crate::wire::state_bytes(6)).is_ok());
        // 200 robots at B = 32: a state of 102 445 bytes
        let e = fits_low_latency(crate::wire::state_bytes(200 * 32)).unwrap_err();
        assert!(e.starts_with("a state of this run is 102445 bytes"), "{e}");
    }

    #[test]
    fn a_session_takes_its_credentials_and_refuses_an_endpoint_of_another_transport() {
        use crate::credentials::{make, HostSpec};
        let (sup, hosts) = make("r", &[HostSpec { name: "b".into(), listens: false }], Link::Quic).unwrap();
        let ends = Endpoints { listen: vec!["quic/127.0.0.1:7447".into()], connect: vec![], connect_timeout_ms: 1000, stall_ms: 600 };
        let c = config(&ends, &sup, Path::new("/nonexistent"), Role::Supervisor).unwrap();
        assert_eq!(c.get_json("listen/endpoints").unwrap().replace(' ', ""), r#"["quic/127.0.0.1:7447"]"#);
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(c.get_json("transport/link/tls/enable_mtls").unwrap(), "true");
        assert_eq!(c.get_json("transport/link/tx/queue/congestion_control/block/wait_before_close").unwrap(), "600000");
        assert_eq!(c.get_json("access_control/default_permission").unwrap(), "\"deny\"");
        let tcp = Endpoints { connect: vec!["tcp/127.0.0.1:7447".into()], ..Default::default() };
        let e = config(&tcp, &hosts[0], Path::new("/nonexistent"), Role::Host).unwrap_err();
        assert!(e.contains("not QUIC"), "{e}");
        let tls = Endpoints { connect: vec!["tls/127.0.0.1:7447".into()], ..Default::default() };
        assert!(config(&tls, &hosts[0], Path::new("/nonexistent"), Role::Host).unwrap_err().contains("not QUIC"));
        // the supervisor lets b publish its own keys only
        let acl = access_control(&sup, Role::Supervisor).to_string();
        assert!(acl.contains(r#""key_exprs":["swarm/report/b","swarm/cmd/b","swarm/learn/b"]"#), "{acl}");
        assert!(acl.contains(r#""cert_common_names":["b"]"#), "{acl}");
    }
}
