//! Who may join a run and what each host may say, as the hosts' sessions configure zenoh, on
//! 127.0.0.1 (sessions of this process): a session without credentials of the run is refused;
//! one with a host's credentials publishes only that host's reports and batches and hears only
//! the state and its own control messages; the same over plain TCP by password.

use hosts::credentials::{make, Credentials, HostSpec, Link};
use hosts::session::{self, Endpoints, Role};
use std::time::{Duration, Instant};
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port on 127.0.0.1")
}

fn hosts() -> [HostSpec; 2] {
    [HostSpec { name: "b".into(), listens: false }, HostSpec { name: "c".into(), listens: false }]
}

fn connect(ep: &str) -> Endpoints {
    Endpoints { listen: vec![], connect: vec![ep.into()], connect_timeout_ms: 1500, stall_ms: 0 }
}

/// Everything `sub` has received so far, as (key, payload).
fn drain(sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>) -> Vec<(String, Vec<u8>)> {
    let mut got = vec![];
    while let Ok(Some(s)) = sub.try_recv() {
        got.push((s.key_expr().as_str().to_string(), s.payload().to_bytes().to_vec()));
    }
    got
}

/// Puts `payload` on `key` from `from` until `sub` has it (true) or 3 s passed (false).
fn arrives(
    from: &zenoh::Session,
    key: &str,
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
) -> bool {
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        from.put(key, b"probe".to_vec()).wait().unwrap();
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(100)) {
            if s.key_expr().as_str() == key {
                return true;
            }
        }
    }
    false
}

/// Sessions without the run's credentials try to join over `link`.
fn a_session_without_credentials_of_the_run_is_refused(link: Link) {
    let (sup, hs) = make("run", &hosts(), link).unwrap();
    let (_, other_run) = make("other", &hosts(), link).unwrap();
    let ep = format!("{}/127.0.0.1:{}", link.scheme(), free_port());
    let listener = session::open_as(&Endpoints { listen: vec![ep.clone()], ..Default::default() }, &sup, Role::Supervisor).unwrap();
    let sub = listener.declare_subscriber("swarm/**").wait().unwrap();

    // another run's credentials for the same name: its certificate is not of this run's
    // authority, and its password is not b's
    assert!(session::open_as(&connect(&ep), &other_run[0], Role::Host).is_err(), "another run's credentials were let in");
    // this run's certificate with a wrong password
    let mut wrong = hs[0].clone();
    wrong.password = "0".repeat(64);
    assert!(session::open_as(&connect(&ep), &wrong, Role::Host).is_err(), "a wrong password was let in");
    // no certificate, no authentication: refused too
    let mut plain = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{}\"]", ep.replace(&format!("{}/", link.scheme()), "tcp/"))),
        ("connect/timeout_ms", "1500".into()),
        ("connect/exit_on_failure", "true".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
    ] {
        plain.insert_json5(k, &v).unwrap();
    }
    if let Ok(s) = zenoh::open(plain).wait() {
        s.put("swarm/report/b", vec![1u8, 2, 3]).wait().unwrap();
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(drain(&sub).is_empty(), "something of a refused session arrived");

    // b's own credentials: in, and its report arrives
    let ok = session::open_as(&connect(&ep), &hs[0], Role::Host).expect("b's credentials open");
    assert!(arrives(&ok, "swarm/report/b", &sub), "b's report did not arrive");
}

#[test]
fn loopback_over_quic_a_session_without_credentials_of_the_run_is_refused() {
    a_session_without_credentials_of_the_run_is_refused(Link::Quic);
}

#[test]
fn loopback_over_tls_a_session_without_credentials_of_the_run_is_refused() {
    a_session_without_credentials_of_the_run_is_refused(Link::Tls);
}

/// A host of the run that holds only its own credentials tries to speak for another host and
/// for the supervisor, and to hear what is not its own.
fn a_host_cannot_speak_or_hear_for_another(link: Link) {
    let (sup, hs) = make("run", &hosts(), link).unwrap();
    let ep = format!("{}/127.0.0.1:{}", link.scheme(), free_port());
    let supervisor = session::open_as(&Endpoints { listen: vec![ep.clone()], ..Default::default() }, &sup, Role::Supervisor).unwrap();
    let at_supervisor = supervisor.declare_subscriber("swarm/**").wait().unwrap();
    let b = session::open_as(&connect(&ep), &hs[0], Role::Host).unwrap();
    let c = session::open_as(&connect(&ep), &hs[1], Role::Host).unwrap();
    // b listens to everything it can; c to its own control messages
    let at_b = b.declare_subscriber("swarm/**").wait().unwrap();
    let b_ctl_c = b.declare_subscriber("swarm/ctl/c").wait().unwrap();
    let c_ctl = c.declare_subscriber("swarm/ctl/c").wait().unwrap();
    let c_state = c.declare_subscriber("swarm/state").wait().unwrap();

    // its own keys go through, so the links are up
    assert!(arrives(&b, "swarm/report/b", &at_supervisor), "{link:?}: b's own report did not arrive");
    assert!(arrives(&supervisor, "swarm/ctl/c", &c_ctl), "{link:?}: c's control message did not reach c");
    assert!(arrives(&supervisor, "swarm/state", &c_state), "{link:?}: the state did not reach c");
    std::thread::sleep(Duration::from_millis(200));
    drain(&at_supervisor);
    drain(&at_b);
    drain(&b_ctl_c);

    // b speaks for c and for the supervisor: a report and batch of c's, a state (with its
    // stop flag), control messages to c and to the supervisor's keys
    for key in ["swarm/report/c", "swarm/cmd/c", "swarm/state", "swarm/ctl/c", "swarm/ctl/b", "swarm/other"] {
        for _ in 0..20 {
            b.put(key, b"forged".to_vec()).wait().unwrap();
        }
    }
    // the supervisor speaks to c (b subscribed to c's control messages)
    for _ in 0..20 {
        supervisor.put("swarm/ctl/c", b"for c only".to_vec()).wait().unwrap();
    }
    std::thread::sleep(Duration::from_millis(500));
    let mut forged: Vec<String> = drain(&at_supervisor).into_iter().filter(|(_, p)| p == b"forged").map(|(k, _)| k).collect();
    forged.dedup();
    assert!(forged.is_empty(), "{link:?}: the supervisor took from b {forged:?}");
    assert!(drain(&c_ctl).iter().all(|(_, p)| p == b"for c only"), "{link:?}: c heard b's forgery");
    assert!(drain(&c_state).is_empty(), "{link:?}: c took a state from b");
    let overheard: Vec<String> =
        drain(&at_b).into_iter().chain(drain(&b_ctl_c)).filter(|(_, p)| p == b"for c only").map(|(k, _)| k).collect();
    assert!(overheard.is_empty(), "{link:?}: b heard c's control messages on {overheard:?}");
}

#[test]
fn loopback_over_quic_a_host_speaks_and_hears_only_for_itself() {
    a_host_cannot_speak_or_hear_for_another(Link::Quic);
}

#[test]
fn loopback_over_tls_a_host_speaks_and_hears_only_for_itself() {
    a_host_cannot_speak_or_hear_for_another(Link::Tls);
}

#[test]
fn loopback_over_plain_tcp_a_host_speaks_and_hears_only_for_itself() {
    a_host_cannot_speak_or_hear_for_another(Link::Tcp);
}

/// A host that listens over `link` is reached by others of the run.
fn a_host_that_listens_lets_in_the_supervisor_only(link: Link) {
    let specs = [HostSpec { name: "b".into(), listens: true }, HostSpec { name: "c".into(), listens: false }];
    let (sup, hs) = make("run", &specs, link).unwrap();
    let ep = format!("{}/127.0.0.1:{}", link.scheme(), free_port());
    let b = session::open_as(&Endpoints { listen: vec![ep.clone()], ..Default::default() }, &hs[0], Role::Host).unwrap();
    let at_b = b.declare_subscriber("swarm/ctl/b").wait().unwrap();
    // c, a host of the same run, is not let in at b
    assert!(session::open_as(&connect(&ep), &hs[1], Role::Host).is_err(), "another host was let in at b");
    // c with the supervisor's password (as a listening host's file holds it) but c's certificate
    let mut posing = hs[1].clone();
    posing.name = hosts::credentials::SUPERVISOR.into();
    posing.password = sup.password.clone();
    if let Ok(s) = session::open_as(&connect(&ep), &posing, Role::Supervisor) {
        for _ in 0..20 {
            s.put("swarm/ctl/b", b"forged".to_vec()).wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(300));
    }
    assert!(drain(&at_b).is_empty(), "b took a message from a host posing as the supervisor");
    // the supervisor is let in, and b hears it
    let s = session::open_as(&connect(&ep), &sup, Role::Supervisor).expect("the supervisor connects to b");
    assert!(arrives(&s, "swarm/ctl/b", &at_b));
    let _: &Credentials = &sup;
}

#[test]
fn loopback_over_quic_a_host_that_listens_lets_in_the_supervisor_only() {
    a_host_that_listens_lets_in_the_supervisor_only(Link::Quic);
}

#[test]
fn loopback_over_tls_a_host_that_listens_lets_in_the_supervisor_only() {
    a_host_that_listens_lets_in_the_supervisor_only(Link::Tls);
}
