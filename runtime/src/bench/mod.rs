//! `swarm bench`: speed figures printed by the binary, measured in one run on this machine, so
//! that every ratio has its baseline from the same minutes: the herding core in process
//! ([`model`]), the multi-process tick against the raw iceoryx2 round trip ([`ipc`]), training
//! through the processes against in process ([`train`]), the recorder's cost ([`record`]).

pub mod ipc;
pub mod model;
pub mod record;
pub mod train;

use crate::rundir::Summary;
use anyhow::anyhow;

fn rate(n: u64, secs: f64) -> String {
    let r = n as f64 / secs;
    if r >= 1e6 {
        format!("{:.2} M/s", r / 1e6)
    } else {
        format!("{:.1} k/s", r / 1e3)
    }
}

/// One supervised run of `s` in a temporary folder (removed afterwards, even on failure);
/// its summary and what `inspect` read from the folder before it went.
fn supervised<T>(
    exe: &std::path::Path,
    s: crate::scenario::Scenario,
    tag: &str,
    inspect: impl FnOnce(&Summary) -> anyhow::Result<T>,
) -> anyhow::Result<(Summary, T)> {
    let out = std::env::temp_dir().join(format!("swarm-bench-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let launch = crate::supervisor::Launch {
        scenario: s,
        out: Some(out.clone()),
        exe: exe.to_path_buf(),
        startup_timeout: std::time::Duration::from_secs(60),
        resume: None,
        on_progress: None,
        on_tick: None,
        record: Default::default(),
        command: "bench".into(),
    };
    let result = crate::supervisor::run(launch).map_err(anyhow::Error::from).and_then(|sm| Ok((inspect(&sm)?, sm)));
    let _ = std::fs::remove_dir_all(&out);
    result.map(|(t, sm)| (sm, t))
}

/// A recorded (or not) run of `s`: its summary and the recording's size in bytes.
fn recorded(exe: &std::path::Path, mut s: crate::scenario::Scenario, record: bool, tag: &str) -> anyhow::Result<(Summary, u64)> {
    s.run.record = record;
    supervised(exe, s, tag, |sm| {
        if record && sm.recording.is_none() {
            return Err(anyhow!("the run was not recorded: {}", sm.recording_note));
        }
        Ok(sm.recording.as_ref().and_then(|r| std::fs::metadata(r).ok()).map(|m| m.len()).unwrap_or(0))
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}
