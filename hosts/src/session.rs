//! The zenoh session of a host: peer mode, no multicast or gossip scouting (only the endpoints
//! given), user/password authentication with the run's secret (zenoh's `transport/auth/usrpwd`),
//! and the key expressions of a run.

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

/// Every host's report key.
pub const REPORT_KEYS: &str = "swarm/report/*";

/// The user and password of a secret file (`USER:PASSWORD` on its first line).
pub fn read_secret(path: &Path) -> Result<(String, String), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read the secret {}: {e}", path.display()))?;
    let line = text.lines().next().unwrap_or("").trim();
    match line.split_once(':') {
        Some((u, p)) if !u.is_empty() && !p.is_empty() && !p.contains(':') => Ok((u.to_string(), p.to_string())),
        _ => Err(format!("the secret {} is not of the form USER:PASSWORD", path.display())),
    }
}

/// A session's endpoints and credentials.
#[derive(Debug, Clone, Default)]
pub struct Endpoints {
    /// Bound, and nothing else.
    pub listen: Vec<String>,
    /// Connected to (retried until `connect_timeout_ms`).
    pub connect: Vec<String>,
    /// How long opening waits for the `connect` endpoints, ms.
    pub connect_timeout_ms: u64,
}

/// The zenoh configuration: peer mode, the endpoints, no scouting, the secret (`secret` as
/// the user/password this session opens with, and as the dictionary it accepts others with).
pub fn config(ends: &Endpoints, secret: &Path) -> Result<zenoh::Config, String> {
    let (user, password) = read_secret(secret)?;
    fn json<T: serde::Serialize + ?Sized>(v: &T) -> String {
        serde_json::to_string(v).unwrap_or_default()
    }
    let mut c = zenoh::Config::default();
    let mut set = |key: &str, value: String| c.insert_json5(key, &value).map_err(|e| format!("zenoh configuration {key} = {value}: {e}"));
    set("mode", json("peer"))?;
    set("listen/endpoints", json(&ends.listen))?;
    set("connect/endpoints", json(&ends.connect))?;
    set("connect/timeout_ms", ends.connect_timeout_ms.to_string())?;
    set("connect/exit_on_failure", "true".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("scouting/gossip/enabled", "false".into())?;
    set("transport/auth/usrpwd/user", json(&user))?;
    set("transport/auth/usrpwd/password", json(&password))?;
    let dict = secret.to_str().ok_or_else(|| format!("the secret's path {} is not UTF-8", secret.display()))?;
    set("transport/auth/usrpwd/dictionary_file", json(dict))?;
    // zenoh's low-latency transport (no QoS queues, no fragmentation: every message must fit
    // one 64 KiB batch), when every host of the run asks for it
    if low_latency() {
        set("transport/unicast/lowlatency", "true".into())?;
        set("transport/unicast/qos/enabled", "false".into())?;
    }
    // zenoh's own tracing and admin space stay out of the run
    set("adminspace/enabled", "false".into())?;
    Ok(c)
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
    fn a_secret_is_user_and_password() {
        let dir = std::env::temp_dir().join(format!("swarm-secret-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("secret");
        std::fs::write(&f, "swarm:abc123\n").unwrap();
        assert_eq!(read_secret(&f).unwrap(), ("swarm".into(), "abc123".into()));
        std::fs::write(&f, "nocolon\n").unwrap();
        assert!(read_secret(&f).unwrap_err().contains("USER:PASSWORD"));
        assert!(read_secret(&dir.join("none")).unwrap_err().contains("cannot read"));
        std::fs::write(&f, "swarm:abc\n").unwrap();
        let ends = Endpoints { listen: vec!["tcp/127.0.0.1:7447".into()], connect: vec![], connect_timeout_ms: 1000 };
        let c = config(&ends, &f).unwrap();
        assert_eq!(c.get_json("listen/endpoints").unwrap().replace(' ', ""), r#"["tcp/127.0.0.1:7447"]"#);
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
