//! `swarm stop RUN`: ends a run as Ctrl-C at its supervisor would.

use super::CliError;
use clap::Args;
use std::time::{Duration, Instant};

/// The arguments of `swarm stop`.
#[derive(Debug, Args)]
pub struct StopArgs {
    /// The run: its folder, the folder's name, or its namespace tag (`swarm ps` lists them).
    pub run: String,
    /// How long to wait for the supervisor to end, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
}

/// `swarm stop`.
pub fn stop(a: StopArgs) -> Result<(), CliError> {
    let info = crate::live::find(&a.run).map_err(anyhow::Error::msg)?;
    crate::os::signal(info.pid, libc::SIGINT);
    let started = Instant::now();
    while crate::live::registry::alive(&info) {
        if started.elapsed() > Duration::from_secs_f64(a.wait) {
            anyhow::bail!("the supervisor of {} (pid {}) is still running {} s after SIGINT", info.run_dir.display(), info.pid, a.wait);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    println!("stopped {} (supervisor pid {}) in {:.2} s", info.run_dir.display(), info.pid, started.elapsed().as_secs_f64());
    Ok(())
}
