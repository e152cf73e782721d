//! End-to-end tests of `swarm top`: a real lock-step run, watched in a tmux pane as a person
//! would (capture-pane to read the screen, send-keys to type).

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A tmux server of this test's own (its own socket), killed when dropped.
struct Tmux {
    socket: String,
}

impl Tmux {
    /// None (and SKIPPED said) when tmux is not installed.
    fn start(name: &str) -> Option<Self> {
        if Command::new("tmux").arg("-V").output().is_err() {
            println!("SKIPPED: tmux is not installed");
            return None;
        }
        Some(Self { socket: format!("swarm-{name}-{}", std::process::id()) })
    }

    fn cmd(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux").arg("-L").arg(&self.socket).args(args).output().expect("tmux runs")
    }

    /// A detached 160 x 50 session `session` running `shell` (then a pause, so that what it said
    /// last stays on the screen).
    fn session(&self, session: &str, shell: &str) {
        let out = self.cmd(&["new-session", "-d", "-s", session, "-x", "160", "-y", "50", &format!("{shell}; echo EXIT=$?; sleep 60")]);
        assert!(out.status.success(), "tmux: {}", String::from_utf8_lossy(&out.stderr));
    }

    fn screen(&self, session: &str) -> String {
        String::from_utf8_lossy(&self.cmd(&["capture-pane", "-p", "-t", session]).stdout).into_owned()
    }

    /// Waits up to `within` for the screen of `session` to satisfy `want`; the last screen.
    fn wait_for(&self, session: &str, within: Duration, want: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            let s = self.screen(session);
            if want(&s) || start.elapsed() > within {
                return s;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.cmd(&["kill-server"]);
    }
}

/// The tick `swarm top` shows: the number after the `tick ` that starts a header line.
fn shown_tick(screen: &str) -> Option<u64> {
    screen.lines().find_map(|l| {
        let rest = l.trim_start_matches(['│', ' ']).strip_prefix("tick ")?;
        rest.split_whitespace().next()?.parse().ok()
    })
}

/// The pid of the `swarm top` of `run` (its command line names the run's folder).
fn top_pid(run: &Path) -> Option<i32> {
    std::fs::read_dir("/proc").ok()?.filter_map(|e| e.ok()).find_map(|e| {
        let cmd = String::from_utf8_lossy(&std::fs::read(e.path().join("cmdline")).ok()?).replace('\0', " ");
        let me = cmd.contains(" top ") && cmd.contains(run.to_str()?) && !cmd.starts_with("sh ") && !cmd.contains("EXIT=");
        me.then(|| e.file_name().to_string_lossy().parse().ok()).flatten()
    })
}

fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) on a process this test started.
    unsafe { libc::kill(pid, sig) };
}

/// A 3000-episode drive run (a minute or more here) with its own runs' registry; the folder,
/// the registry and the supervisor, once the run ticks.
fn start_run(name: &str) -> (PathBuf, PathBuf, std::process::Child) {
    let dir = temp_dir(name);
    let (run, registry) = (dir.join("run"), dir.join("registry"));
    let sup = swarm()
        .args(["run", "--no-record", "--policy", "drive", "--episodes", "3000", "--out", run.to_str().unwrap()])
        .env("SWARM_RUNS_DIR", &registry)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_for_trace(&run, 50);
    (run, registry, sup)
}

#[test]
fn top_in_a_tmux_pane_shows_the_run_ticking_a_stopped_top_costs_it_nothing_and_top_ends_with_it() {
    let Some(tmux) = Tmux::start("top") else { return };
    let (run, registry, mut sup) = start_run("top");
    let swarm = env!("CARGO_BIN_EXE_swarm");
    let env = format!("SWARM_RUNS_DIR='{}'", registry.display());
    tmux.session("watch", &format!("{env} '{swarm}' top '{}'", run.display()));
    let first = tmux.wait_for("watch", Duration::from_secs(20), |s| shown_tick(s).is_some_and(|t| t > 0));
    let t1 = shown_tick(&first).unwrap_or_else(|| panic!("no tick on the screen:\n{first}"));
    assert!(first.contains("deadline misses") && first.contains("follower") && first.contains("last command"), "{first}");
    std::thread::sleep(Duration::from_secs(1));
    let second = tmux.screen("watch");
    let t2 = shown_tick(&second).unwrap_or_else(|| panic!("no tick on the screen:\n{second}"));
    assert!(t2 > t1, "the tick did not advance in a second: {t1} then {t2}\n{second}");
    println!("top showed tick {t1}, then {t2} a second later");

    // a top that stops for a second: the run does not wait for it, and it catches up
    let pid = top_pid(&run).expect("the top process");
    signal(pid, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(1));
    signal(pid, libc::SIGCONT);
    let after = tmux.wait_for("watch", Duration::from_secs(5), |s| shown_tick(s).is_some_and(|t| t > t2 + 100));
    assert!(shown_tick(&after).is_some_and(|t| t > t2 + 100), "top did not catch up after SIGCONT:\n{after}");

    // a second top, quit with `q`: the terminal is given back
    tmux.session("quit", &format!("{env} '{swarm}' top '{}'", run.display()));
    tmux.wait_for("quit", Duration::from_secs(20), |s| shown_tick(s).is_some());
    tmux.cmd(&["send-keys", "-t", "quit", "q"]);
    let quit = tmux.wait_for("quit", Duration::from_secs(10), |s| s.contains("EXIT="));
    assert!(quit.contains("EXIT=0") && shown_tick(&quit).is_none(), "{quit}");

    // the run ends (Ctrl-C to its supervisor): the top still watching says so and exits
    signal(sup.id() as i32, libc::SIGINT);
    let ended = tmux.wait_for("watch", Duration::from_secs(20), |s| s.contains("EXIT="));
    assert!(ended.contains("has ended") && ended.contains("EXIT=0"), "{ended}");
    let status = sup.wait().unwrap();
    assert!(!status.success(), "an interrupted run is not a success");
    let s = summary(&run);
    assert!(s["status"].as_str().unwrap().contains("interrupted"), "{}", s["status"]);
    assert_eq!(s["deadline_misses"], 0, "a watching top cost the run a deadline miss");
    assert!(s["ticks"].as_u64().unwrap() > t2);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty(), "shared memory left: {:?}", shm_of(s["namespace"].as_str().unwrap()));
    assert_eq!(s["shm_left"].as_array().map(Vec::len), Some(0), "{}", s["shm_left"]);
    assert!(top_pid(&run).is_none(), "a top still runs");
}

#[test]
fn top_without_a_run_or_with_several_says_which_and_fails() {
    let dir = temp_dir("top-choose");
    let registry = dir.join("registry");
    let top = |args: &[&str]| swarm().arg("top").args(args).env("SWARM_RUNS_DIR", &registry).output().unwrap();
    let out = top(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.starts_with("swarm: error: no swarm runs on this host"), "{err}");
    let out = top(&["nothing-such"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("swarm: error:") && err.contains("nothing-such"), "{err}");

    // two runs in the registry (one real run entered twice): top names them and asks which
    let (run, own_registry, mut sup) = start_run("top-several");
    let entry = std::fs::read_dir(&own_registry).unwrap().next().unwrap().unwrap().path();
    let text = std::fs::read_to_string(&entry).unwrap();
    let info: serde_json::Value = serde_json::from_str(&text).unwrap();
    let tag = info["namespace"].as_str().unwrap();
    std::fs::create_dir_all(&registry).unwrap();
    std::fs::write(registry.join(format!("{tag}.json")), &text).unwrap();
    std::fs::write(registry.join("other1.json"), text.replace(tag, "other1")).unwrap();
    let out = top(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("2 swarm runs are running") && err.contains(run.to_str().unwrap()), "{err}");
    // named, but not on a terminal
    let out = top(&[tag]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("swarm: error: swarm top draws on a terminal"), "{err}");
    signal(sup.id() as i32, libc::SIGINT);
    sup.wait().unwrap();
    let s = summary(&run);
    assert!(shm_of(s["namespace"].as_str().unwrap()).is_empty());
}
