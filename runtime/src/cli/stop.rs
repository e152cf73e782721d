//! `swarm stop RUN`: ends a run as Ctrl-C at its supervisor would.

use super::{flags, CliError};
use crate::scenario::fields::Range;
use clap::Args;
use std::time::{Duration, Instant};

/// The arguments of `swarm stop`.
#[derive(Debug, Args)]
pub struct StopArgs {
    /// The run: its folder, the folder's name, or its namespace tag (`swarm ps` lists them).
    pub run: String,
    /// How long to wait for the supervisor to end, seconds.
    #[arg(long = "wait-s", alias = "wait", value_name = "S", default_value_t = 10.0, allow_negative_numbers = true, value_parser = wait_s)]
    pub wait_s: f64,
}

/// `--wait-s`: up to a year of seconds.
fn wait_s(s: &str) -> Result<f64, String> {
    flags::within(s, Range::Within(0.0, 365.0 * 86_400.0))
}

/// `swarm stop`.
pub fn stop(a: StopArgs) -> Result<(), CliError> {
    let info = crate::live::find(&a.run).map_err(anyhow::Error::msg)?;
    crate::os::signal(info.pid, libc::SIGINT);
    let started = Instant::now();
    while crate::live::registry::alive(&info) {
        if started.elapsed() > Duration::from_secs_f64(a.wait_s) {
            anyhow::bail!("the supervisor of {} (pid {}) is still running {} s after SIGINT", info.run_dir.display(), info.pid, a.wait_s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    println!("stopped {} (supervisor pid {}) in {:.2} s", info.run_dir.display(), info.pid, started.elapsed().as_secs_f64());
    Ok(())
}
