//! A hostile robot host, for `tests/hosts.rs`: a second zenoh session with a robot host's own
//! credentials that, during a run, tries what a compromised host would, for about ten seconds:
//!
//! - greets as a second agent of that host's name;
//! - speaks as the host's real agent (whose instance it reads from the supervisor's messages to it):
//!   hands over files it does not own (`summary.json`, `hosts/supervisor.json`, `trace.jsonl`)
//!   and 100 MB of one it does (over its 16 MiB cap), in parts, and 24 MB as one message;
//! - publishes a state with the stop flag, another host's command batch, report and control
//!   message;
//! - subscribes to the state and to its own and another host's control messages, and never
//!   reads them.
//!
//! Usage: `hostile --connect ENDPOINT --secret HOST.json --other NAME --owned FILE`. Prints one
//! line per attempt; exits 0 when it could try them all.

use hosts::credentials;
use hosts::session::{self, Endpoints, Role};
use hosts::wire::{self, FromHost};
use runtime::msg::{StateHeader, FLAG_STOP};
use std::time::{Duration, Instant};
use zenoh::Wait;

fn arg(args: &[String], name: &str) -> Result<String, String> {
    args.iter().position(|a| a == name).and_then(|k| args.get(k + 1)).cloned().ok_or_else(|| format!("{name} VALUE is required"))
}

fn main() {
    if let Err(e) = run() {
        eprintln!("hostile: {e}");
        std::process::exit(1);
    }
}

fn run() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let (ep, secret, other, owned) = (arg(&args, "--connect")?, arg(&args, "--secret")?, arg(&args, "--other")?, arg(&args, "--owned")?);
    let creds = credentials::read(std::path::Path::new(&secret))?;
    let me = creds.name.clone();
    let ends = Endpoints { connect: vec![ep], connect_timeout_ms: 10_000, ..Default::default() };
    let s = session::open_as(&ends, &creds, Role::Host)?;
    // its puts never wait for a congested link: an attacker does not care what is lost
    let put = |key: String, bytes: Vec<u8>| {
        s.put(key, bytes).congestion_control(zenoh::qos::CongestionControl::Drop).wait().map_err(|e| e.to_string())
    };
    // the instance of the host's real agent, from what the supervisor says to it: with it, the
    // twin speaks as that agent; without it, as a second agent of the name
    let ctl = s.declare_subscriber(session::ctl_key(&me)).wait().map_err(|e| e.to_string())?;
    let agent = ctl
        .recv_timeout(Duration::from_secs(5))
        .ok()
        .flatten()
        .and_then(|m| wire::decode::<(u64, wire::ToHost)>(&m.payload().to_bytes()).ok())
        .map(|(to, _)| to)
        .ok_or("heard nothing the supervisor said to the real agent")?;
    drop(ctl);
    println!("hostile: speaking as the agent of instance {agent:#x}");
    let report_as = |instance: u64, m: &FromHost| put(session::report_key(&me), wire::encode(&(instance, m)));
    let report = |m: &FromHost| report_as(agent, m);
    let started = Instant::now();
    println!("hostile: greeting as a second agent of {me}");
    report_as(0x0bad, &FromHost::Hello { pid: 4242, joined: false })?;
    for name in ["summary.json", "hosts/supervisor.json", "trace.jsonl", "../outside"] {
        println!("hostile: handing over {name}");
        report(&FromHost::File { name: name.into(), at: 0, bytes: b"forged".to_vec() })?;
    }
    println!("hostile: handing over 100 MB of {owned} in parts");
    let part = vec![b'x'; session::FILE_CHUNK];
    // (these wait for room, so that every part reaches the supervisor)
    for k in 0..(100 << 20) / session::FILE_CHUNK {
        let m = FromHost::File { name: owned.clone(), at: (k * session::FILE_CHUNK) as u64, bytes: part.clone() };
        s.put(session::report_key(&me), wire::encode(&(agent, m)))
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| e.to_string())?;
    }
    println!("hostile: handing over 24 MB in one message");
    report(&FromHost::File { name: owned.clone(), at: 0, bytes: vec![b'y'; 24 << 20] })?;
    println!("hostile: publishing a state with the stop flag");
    let mut state = vec![];
    let h = StateHeader {
        version: runtime::msg::MSG_VERSION,
        flags: FLAG_STOP,
        tick: 1,
        round: 0,
        episode_tick: 0,
        arenas: 1,
        leaders: 1,
        followers: 0,
    };
    wire::encode_state(&mut state, &h, &[runtime::msg::Pose { x: 0.0, y: 0.0 }]);
    for _ in 0..20 {
        put(session::STATE_KEY.into(), state.clone())?;
    }
    println!("hostile: speaking for host {other}");
    for _ in 0..20 {
        put(session::cmd_key(&other), wire::Batch::new().bytes().to_vec())?;
        put(session::report_key(&other), wire::encode(&(0x0bad_u64, FromHost::Bye)))?;
        put(session::ctl_key(&other), wire::encode(&(0u64, wire::ToHost::End)))?;
    }
    // subscriptions it never reads (after its own puts: a full subscription holds up its
    // session's puts on the same keys too)
    let _unread: Vec<_> = [session::STATE_KEY.to_string(), session::ctl_key(&me), session::ctl_key(&other)]
        .into_iter()
        .filter_map(|k| s.declare_subscriber(k).wait().ok())
        .collect();
    println!("hostile: greeting on, and never reading what it subscribed to");
    while started.elapsed() < Duration::from_secs(10) {
        report_as(0x0bad, &FromHost::Hello { pid: 4242, joined: false })?;
        std::thread::sleep(Duration::from_millis(200));
    }
    println!("hostile: done");
    use std::io::Write;
    let _ = std::io::stdout().flush();
    // gone without a goodbye (and without waiting for zenoh's threads)
    // SAFETY: _exit(2) ends the process at once; nothing of it is used after.
    unsafe { libc::_exit(0) }
}
