//! The recorder process: started before the robots so that it sees the first tick, and given
//! time to close the recording after the run.

use super::spawn::{describe, wait_for, Proc, Spawner};
use super::{Launch, RERUN_VERSION};
use crate::child::RecorderArgs;
use crate::rundir::{RecordingStats, RunDir};
use crate::transport::{self as ipc, Svc};
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

/// The recorder binary of `launch`.
fn recorder_exe(launch: &Launch) -> PathBuf {
    launch.record.recorder.clone().unwrap_or_else(|| launch.exe.with_file_name("swarm-recorder"))
}

/// Starts `swarm-recorder` for the run and waits until its ports are open (it writes
/// `recorder.ready`); its output goes to `logs/recorder.log`. An error says why there is no
/// recording (the run goes on without one).
pub fn start(launch: &Launch, spawner: &Spawner, node: &iceoryx2::prelude::Node<Svc>) -> Result<Proc, String> {
    let exe = recorder_exe(launch);
    if !exe.is_file() {
        return Err(format!(
            "no recorder binary at {} (build it with `cargo build --release --workspace`; a cold build takes about 10 min)",
            exe.display()
        ));
    }
    let dir = &spawner.dir;
    let ready = dir.recorder_ready();
    let args = RecorderArgs {
        run_dir: dir.path().to_path_buf(),
        ns: spawner.base.ns.clone(),
        prefix: spawner.base.prefix.clone(),
        viewer: launch.record.viewer,
        connect: launch.record.connect.clone(),
        trajectory_every: launch.scenario.run.record_every as u64,
        ready_file: Some(ready.clone()),
    };
    let mut cmd = Command::new(&exe);
    cmd.args(args.to_args());
    let child = spawner.start(&mut cmd, "recorder", 0).map_err(|e| e.to_string())?;
    let mut p = Proc { role: "recorder", id: 0, child: child.into(), status: None };
    let log = dir.log("recorder", 0);
    let started = Instant::now();
    while !ready.exists() {
        if let Ok(Some(st)) = p.child.try_wait() {
            p.status = Some(st);
            return Err(format!("the recorder ended with {} while starting; see {}", describe(Some(st)), log.display()));
        }
        if started.elapsed() > Duration::from_secs(60) || !ipc::pause(node, Duration::from_millis(5)) {
            p.child.kill_and_wait();
            return Err(format!("the recorder did not connect within 60 s; see {}", log.display()));
        }
    }
    Ok(p)
}

/// Lets the recorder finish the recording once the run's processes are gone: it ends on the
/// world's stop state (and, training, on the learner's last progress); one that is still
/// running 10 s later (at once when the run `failed`) gets SIGTERM, on which it records what
/// it has and closes the file properly, and is killed only after another 60 s. Returns the
/// recording, the recorder's statistics and how to open it.
pub fn finish(r: &mut Proc, dir: &RunDir, failed: bool) -> (Option<PathBuf>, Option<RecordingStats>, String) {
    let grace = if failed { Duration::ZERO } else { Duration::from_secs(10) };
    if r.status.is_none() && !wait_for(r, grace) {
        if !failed {
            eprintln!("swarm: the recorder is still writing 10 s after the run; asking it to close the recording");
        }
        r.child.signal(libc::SIGTERM);
        if !wait_for(r, Duration::from_secs(60)) {
            r.status = r.child.kill_and_wait();
        }
    }
    let file = dir.recording();
    let stats: Option<RecordingStats> = RunDir::read_json(&dir.recording_stats()).ok();
    let ok = r.status.is_some_and(|s| s.success());
    if !file.is_file() {
        let note = format!("the recorder wrote no file ({}); see {}", describe(r.status), dir.log("recorder", 0).display());
        return (None, stats, note);
    }
    let shown = std::path::absolute(&file).unwrap_or(file.clone());
    let mut note = format!(
        "open it with `rerun {}` (the viewer of rerun {RERUN_VERSION}: pip install rerun-sdk=={RERUN_VERSION}, or cargo install rerun-cli --version {RERUN_VERSION} --locked)",
        shown.display()
    );
    if !ok {
        note = format!("the recorder ended with {} (see logs/recorder.log); {note}", describe(r.status));
    }
    // a viewer that never came up or went away (`--viewer` where no window can open, a closed
    // viewer): the file is complete, the stream is not
    if let Some(e) = stats.as_ref().and_then(|s| s.flush_error.as_ref()) {
        note = format!("{note}; the live stream to the viewer failed: {e}");
    }
    (Some(file), stats, note)
}
