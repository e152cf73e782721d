//! SIGINT and SIGTERM: the swarm's own handler, and the checks and sleeps that notice them.

use iceoryx2::prelude::*;
use std::time::Duration;

/// The first termination signal (SIGINT, SIGTERM) this process got, 0 before one came. Sticky:
/// reading it does not reset it.
static TERMINATION: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_termination(signal: libc::c_int) {
    // async-signal-safe: one atomic operation
    let _ = TERMINATION.compare_exchange(0, signal, std::sync::atomic::Ordering::SeqCst, std::sync::atomic::Ordering::SeqCst);
}

/// Installs the swarm's own handler for SIGINT and SIGTERM (once per process; every node is
/// created after it). iceoryx2's handler keeps only the last signal of any kind, and reading its
/// flag clears it: a SIGCONT that came after a SIGTERM, before anything read the flag, overwrote
/// the request, and `Node::wait` consumed a request that came while the process was not asleep,
/// so the caller that asked next saw none. iceoryx2 installs
/// its handler for every non-fatal signal the first time anything asks it for one; that is done
/// first here, so that it cannot replace this one later.
pub(super) fn install_termination_handler() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = iceoryx2_bb_posix::signal::SignalHandler::last_signal();
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction is a valid value; the handler is async-signal-safe. No
            // SA_RESTART: a blocking wait (the futex doorbell, a sleep) returns EINTR, so a
            // sleeping process sees the request at once.
            unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_termination as extern "C" fn(libc::c_int) as libc::sighandler_t;
                libc::sigemptyset(&mut action.sa_mask);
                if libc::sigaction(signal, &action, std::ptr::null_mut()) != 0 {
                    eprintln!("warning: cannot install the handler of signal {signal}: {}", std::io::Error::last_os_error());
                }
            }
        }
    });
}

/// True once the process got SIGINT or SIGTERM (the swarm's handler sets a flag that stays set;
/// reading it costs no system call and takes no lock, so hot loops may ask every tick).
pub fn terminated<S: iceoryx2::service::Service>(_node: &Node<S>) -> bool {
    TERMINATION.load(std::sync::atomic::Ordering::Relaxed) != 0
}

/// The same for a process without a node yet (the host agent): installs the handler, then
/// says whether SIGINT or SIGTERM came.
pub fn termination_requested() -> bool {
    install_termination_handler();
    TERMINATION.load(std::sync::atomic::Ordering::Relaxed) != 0
}

/// Sleeps `d` (less when a signal arrives); false when the process was asked to terminate
/// (SIGINT, SIGTERM). Other signals (SIGCONT after a `kill -STOP`, a debugger's) cut the sleep
/// short and nothing else.
pub fn pause<S: iceoryx2::service::Service>(node: &Node<S>, d: Duration) -> bool {
    if !terminated(node) {
        let _ = node.wait(d);
    }
    !terminated(node)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transport::Namespace;

    /// Signals sent to this test's own process would reach every test of the binary: the test
    /// runs in a child process of the test binary, which runs only this test.
    #[test]
    fn a_termination_request_stays_seen_whatever_comes_before_or_after_it() {
        const NAME: &str = "transport::signals::tests::a_termination_request_stays_seen_whatever_comes_before_or_after_it";
        if std::env::var_os("SWARM_SIGNAL_TEST_CHILD").is_none() {
            let exe = std::env::current_exe().expect("the test binary's path");
            let out = std::process::Command::new(exe)
                .args(["--exact", NAME, "--nocapture", "--test-threads", "1"])
                .env("SWARM_SIGNAL_TEST_CHILD", "1")
                .output()
                .expect("the test binary runs");
            let stdout = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success() && stdout.contains("1 passed"), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
            return;
        }
        let ns = Namespace::new(&format!("sigtest{}", std::process::id())).unwrap();
        let node = ns.node("signals").unwrap();
        let raise = |s| {
            // SAFETY: raise(3) on this process, whose handlers for these signals only store a flag
            assert_eq!(unsafe { libc::raise(s) }, 0);
        };
        assert!(pause(&node, Duration::from_millis(1)) && !terminated(&node));
        raise(libc::SIGCONT);
        assert!(pause(&node, Duration::from_millis(1)), "SIGCONT is not a termination request");
        // a request that comes while the process is awake: iceoryx2's `Node::wait` took it
        // from its flag and the caller that asked next saw none
        raise(libc::SIGTERM);
        assert!(!pause(&node, Duration::from_millis(1)));
        assert!(!pause(&node, Duration::from_millis(1)), "asking again still sees it");
        // a signal after it (SIGCONT when a stopped process is continued) does not overwrite it
        raise(libc::SIGCONT);
        assert!(terminated(&node));
        drop(node);
        ns.remove_all().unwrap();
        assert!(ns.shm_files().is_empty());
    }
}
