//! Recording through the supervisor, as a user gets it: `swarm train` and `swarm run` start the
//! real `swarm-recorder` next to the `swarm` binary, and the real `rerun` command line reads the
//! run folder's `recording.rrd` back.

mod harness;
use harness::*;
use std::path::Path;
use std::process::Command;

fn swarm(args: &[&str]) -> std::process::Output {
    let out = Command::new(swarm_exe()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "swarm {args:?} failed:\nstdout: {}\nstderr: {}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Checks the recording of a run folder with `rerun rrd verify`; returns its `rrd print -vvv`.
fn verified(cli: &Path, dir: &Path) -> (String, std::collections::HashMap<String, usize>) {
    let s = summary(dir);
    let file = dir.join("recording.rrd");
    assert_eq!(s["recording"].as_str(), Some(file.to_str().unwrap()), "{s}");
    assert!(s["recording_note"].as_str().unwrap().contains(&format!("rerun {}", std::path::absolute(&file).unwrap().display())), "{s}");
    assert_eq!(s["recorder"]["metrics_lost"], 0, "{s}");
    assert_eq!(s["recorder"]["stopped"], true, "{s}");
    let name = file.display().to_string();
    rerun(cli, &["rrd", "verify", &name]);
    (rerun(cli, &["rrd", "print", "-vvv", &name]), row_counts(&rerun(cli, &["rrd", "print", &name])))
}

#[test]
fn swarm_train_records_the_learner_and_the_supervisor() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    let dir = temp_dir("supervised-train");
    let scenario = dir.join("train.toml");
    std::fs::write(
        &scenario,
        "name = \"viz-train\"\nseed = 5\n[herding]\nleaders = 1\nfollowers = 2\nhorizon = 10\n[train]\nepisodes = 6\narenas = 2\nfit_steps = 5\nbatch = 8\n",
    )
    .unwrap();
    let run = dir.join("run");
    let out = swarm(&["train", scenario.to_str().unwrap(), "--no-eval", "--record-every", "2", "--out", run.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("recording") && text.contains("recording.rrd"), "{text}");
    let (printed, rows) = verified(&cli, &run);
    let s = summary(&run);
    assert_eq!(s["episodes_fitted"], 6);
    // one learner row per fitted episode, on the episode timeline
    for e in ["loss", "return", "mean_return", "weights_version"] {
        assert_eq!(rows.get(&format!("/learner/{e}")), Some(&6), "/learner/{e}: {rows:?}");
    }
    assert_eq!(s["recorder"]["learner_updates"], 6);
    // every process's start as a supervisor event: world, learner, recorder, 3 robots
    assert!(rows.get("/supervisor").copied().unwrap_or(0) >= 6, "{rows:?}");
    for who in ["world 0 started", "learner 0 started", "recorder 0 started", "leader 0 started", "follower 2 started"] {
        assert!(printed.contains(who), "no supervisor event {who:?}");
    }
    // trajectories of episodes 0, 2, 4 and the last round (4, 5): 4 of 6 per arena-episode
    let states_per_episode = 10 + 1;
    let discs: usize = (0..2).map(|a| rows.get(&format!("/arena/{a}/followers")).copied().unwrap_or(0) - 1).sum();
    let rec = &s["recorder"];
    assert_eq!(discs as u64, rec["frames"].as_u64().unwrap(), "{rows:?}");
    // a frame not drawn was counted: skipped, or its state lost (the machine overloaded)
    let accounted = rec["frames"].as_u64().unwrap() + rec["frames_skipped"].as_u64().unwrap();
    if rec["states_lost"] == 0 {
        assert_eq!(accounted, 4 * states_per_episode as u64, "{rec}");
    } else {
        assert!(accounted < 4 * states_per_episode as u64, "{rec}");
    }
    // metrics of every tick of the traced episodes, the outcome of every episode
    let j: usize = (0..2).map(|a| rows[&format!("/metrics/J/{a}")]).sum();
    assert_eq!(j, 4 * states_per_episode);
    assert_eq!(rows["/episodes/success"], 6);
    assert!(runtime::transport::shm_names().iter().all(|n| !n.contains(s["namespace"].as_str().unwrap())));
}

#[test]
fn a_killed_robot_shows_in_the_recording_as_supervisor_events() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    let dir = temp_dir("supervised-kill");
    let scenario = dir.join("kill.toml");
    std::fs::write(
        &scenario,
        "name = \"viz-kill\"\n[herding]\nleaders = 1\nfollowers = 2\nhorizon = 30\n[run]\npolicy = \"drive\"\nepisodes = 2\n\
         [restart.robot]\npolicy = \"on-failure\"\n[[faults]]\ntarget = \"robot:2\"\nkind = \"kill\"\nat = 12\n",
    )
    .unwrap();
    let run = dir.join("run");
    swarm(&["run", scenario.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    let s = summary(&run);
    assert_eq!(s["restarts"], 1, "{s}");
    let (printed, rows) = verified(&cli, &run);
    for line in ["follower 2 (pid", "ended with signal 9", "restarting in", "restarted as pid"] {
        assert!(printed.contains(line), "no supervisor event with {line:?}");
    }
    // the restart is a warning in the viewer's log
    assert!(printed.contains("WARN"), "supervisor warnings");
    // every tick's metrics, the robot's missed ticks counted
    assert_eq!(rows["/metrics/J/0"], 2 * 31);
    let misses: Vec<f64> = rows_by_entity(&printed)["/runtime/deadline_misses"]
        .iter()
        .filter(|r| r.contains_key("tick"))
        .map(|r| numbers(&r["Scalars:scalars"])[0])
        .collect();
    assert_eq!(misses.len(), 60);
    assert_eq!(misses.last().copied(), s["deadline_misses"].as_f64(), "the last count is the run's");
    assert!(misses.windows(2).all(|w| w[0] <= w[1]), "a running count");
}

#[test]
fn viewer_without_a_viewer_installed_still_writes_the_file() {
    let dir = temp_dir("supervised-viewer");
    let run = dir.join("run");
    // a PATH without any `rerun`
    let out = Command::new(swarm_exe())
        .args(["run", "--episodes", "1", "--viewer", "--out", run.to_str().unwrap()])
        .env("PATH", "/usr/bin:/bin")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = summary(&run);
    assert_eq!(s["status"], "ok");
    assert!(run.join("recording.rrd").is_file());
    assert!(s["recording_note"].as_str().unwrap().starts_with("open it with `rerun "), "{s}");
    let log = std::fs::read_to_string(run.join("logs/recorder.log")).unwrap();
    assert!(log.contains("no `rerun` binary on PATH, recording to the file only"), "{log}");
    assert_eq!(s["recorder"]["metrics"], 101 + 1, "every state's metrics and the stop: {s}");
    if let Some(cli) = rerun_cli() {
        rerun(&cli, &["rrd", "verify", run.join("recording.rrd").to_str().unwrap()]);
    }
}

/// `--viewer` with the real `rerun` on PATH, on a machine where it cannot open a window (no
/// display): the viewer starts and dies, the run still succeeds with its whole file, and the
/// summary says that the live stream failed. Skipped when something already listens on the
/// viewer's port (a viewer of the user's would get the stream).
#[test]
fn viewer_that_cannot_open_a_window_still_gets_the_file_written() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    if std::net::TcpStream::connect(("127.0.0.1", 9876)).is_ok() {
        eprintln!("\n!!!!! SKIPPED: something listens on 127.0.0.1:9876, the port a spawned viewer takes !!!!!\n");
        return;
    }
    let dir = temp_dir("supervised-viewer-headless");
    let run = dir.join("run");
    let bin = cli.parent().expect("the rerun command line's folder");
    let out = Command::new(swarm_exe())
        .args(["run", "--episodes", "1", "--viewer", "--out", run.to_str().unwrap()])
        .env("PATH", format!("{}:/usr/bin:/bin", bin.display()))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .env("RERUN_ANALYTICS", "false")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let log = std::fs::read_to_string(run.join("logs/recorder.log")).unwrap();
    assert!(!log.contains("no `rerun` binary on PATH"), "the viewer was not spawned: {log}");
    let s = summary(&run);
    assert_eq!(s["status"], "ok", "{s}");
    let note = s["recording_note"].as_str().unwrap();
    assert!(note.contains("the live stream to the viewer failed"), "{note}\n{log}");
    assert!(s["recorder"]["flush_error"].is_string(), "{s}");
    // the file has every frame all the same
    let (_, rows) = verified(&cli, &run);
    assert_eq!(rows["/arena/0/followers"], 101 + 1, "{s}");
    assert_eq!(s["recorder"]["metrics"], 101 + 1, "{s}");
}

/// The rerun server of a test, in a process group of its own: `rerun` is a Python wrapper that
/// starts the real server as its child, and a signal must reach both. Killed when the test
/// ends, failed or not.
struct Server(std::process::Child);

impl Server {
    fn spawn(cmd: &mut Command) -> Self {
        use std::os::unix::process::CommandExt;
        // SAFETY: signal(2) is async-signal-safe; between fork and exec it only resets SIGINT,
        // which a parent started in the background (a shell without job control) ignores, and
        // an ignored SIGINT is inherited through exec: the server would never stop.
        unsafe {
            cmd.pre_exec(|| {
                libc::signal(libc::SIGINT, libc::SIG_DFL);
                Ok(())
            });
        }
        Self(cmd.process_group(0).spawn().expect("cannot start the rerun server"))
    }

    /// Sends `sig` to the server's process group.
    fn signal(&self, sig: libc::c_int) {
        // SAFETY: kill(2) on the process group this test started.
        unsafe { libc::kill(-(self.0.id() as i32), sig) };
    }

    /// Stops the server with SIGINT (it then writes out what it received); fails the test if it
    /// is still running after `limit`.
    fn stop(&mut self, limit: std::time::Duration) {
        self.signal(libc::SIGINT);
        let start = std::time::Instant::now();
        while self.0.try_wait().expect("waiting for the rerun server").is_none() {
            assert!(start.elapsed() < limit, "the rerun server did not stop within {limit:?} of SIGINT");
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.signal(libc::SIGKILL);
        let _ = self.0.wait();
    }
}

#[test]
fn connect_streams_the_run_to_a_running_rerun_server() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    let dir = temp_dir("supervised-connect");
    let live = dir.join("live.rrd");
    // a free port, then the real rerun gRPC server saving what it receives
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut server = Server::spawn(
        Command::new(&cli)
            .args(["--port", &port.to_string(), "--save", live.to_str().unwrap()])
            .env("RERUN_ANALYTICS", "false")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null()),
    );
    let up = std::time::Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(up.elapsed() < std::time::Duration::from_secs(30), "the rerun server did not listen on {port}");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let run = dir.join("run");
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    swarm(&["run", "--episodes", "1", "--connect", &url, "--out", run.to_str().unwrap()]);
    // the server writes the file as it receives; SIGINT ends it cleanly
    std::thread::sleep(std::time::Duration::from_millis(500));
    server.stop(std::time::Duration::from_secs(30));
    // (a streamed save has no footer: `rrd verify` wants one, `rrd print` reads it)
    let streamed = row_counts(&rerun(&cli, &["rrd", "print", live.to_str().unwrap()]));
    let (_, file) = verified(&cli, &run);
    // the viewer got what the file got: every frame, every metric
    for e in ["/arena/0/followers", "/arena/0/leaders", "/metrics/J/0", "/runtime/tick_latency_us"] {
        assert_eq!(streamed.get(e), file.get(e), "{e}: streamed {:?}, file {:?}", streamed.get(e), file.get(e));
    }
    assert_eq!(file["/arena/0/followers"], 101 + 1);
}
