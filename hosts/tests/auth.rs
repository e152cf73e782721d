//! zenoh's user/password authentication as the hosts configure it, on 127.0.0.1 (two sessions
//! of this process): a session with another secret, or with none, is refused, and nothing it
//! puts reaches a subscriber of the run; a session with the secret gets through.

use hosts::session::{self, Endpoints};
use std::time::Duration;
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port on 127.0.0.1")
}

#[test]
fn loopback_a_session_without_the_secret_is_refused_and_nothing_it_puts_arrives() {
    let dir = std::env::temp_dir().join(format!("swarm-auth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (good, wrong) = (dir.join("secret"), dir.join("wrong"));
    std::fs::write(&good, "swarm:5f3c0a9e2b7d4c1f\n").unwrap();
    std::fs::write(&wrong, "swarm:0000000000000000\n").unwrap();
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let listener = session::open(session::config(&Endpoints { listen: vec![ep.clone()], ..Default::default() }, &good).unwrap()).unwrap();
    let sub = listener.declare_subscriber("swarm/**").wait().unwrap();
    let connect = Endpoints { listen: vec![], connect: vec![ep.clone()], connect_timeout_ms: 1500 };

    // another secret: the handshake fails, the session does not open
    let bad = session::open(session::config(&connect, &wrong).unwrap());
    assert!(bad.is_err(), "a session with another secret was let in");

    // no authentication at all: refused too
    let mut plain = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        ("connect/endpoints", format!("[\"{ep}\"]")),
        ("connect/timeout_ms", "1500".into()),
        ("connect/exit_on_failure", "true".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
    ] {
        plain.insert_json5(k, &v).unwrap();
    }
    match zenoh::open(plain).wait() {
        Err(_) => {}
        Ok(s) => {
            // had it opened, nothing it says may arrive
            s.put("swarm/cmd/b", vec![1u8, 2, 3]).wait().unwrap();
            std::thread::sleep(Duration::from_millis(300));
            panic!("a session without authentication opened");
        }
    }
    assert!(sub.try_recv().unwrap().is_none(), "something of a refused session arrived");

    // the secret: in, and what it puts arrives
    let ok = session::open(session::config(&connect, &good).unwrap()).expect("the right secret opens");
    let until = std::time::Instant::now() + Duration::from_secs(5);
    let mut got = None;
    while got.is_none() && std::time::Instant::now() < until {
        ok.put("swarm/cmd/b", vec![7u8]).wait().unwrap();
        got = sub.recv_timeout(Duration::from_millis(100)).unwrap();
    }
    assert_eq!(got.expect("the authenticated put arrives").payload().to_bytes().as_ref(), &[7u8]);
    let _ = std::fs::remove_dir_all(&dir);
}
