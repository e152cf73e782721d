//! `swarm echo RUN SERVICE` (the messages as JSON lines) and `swarm hz RUN SERVICE` (their rate).

use super::{flags, CliError};
use crate::live::observe::{Observer, Service};
use clap::Args;
use std::io::Write;
use std::time::{Duration, Instant};

/// The arguments of `swarm echo` and `swarm hz`.
#[derive(Debug, Args)]
pub struct EchoArgs {
    /// The run: its folder, the folder's name, or its namespace tag (`swarm ps` lists them).
    pub run: String,
    /// `state`, `cmd/ID`, `metrics`, `transitions`, `weights` or `events`.
    pub service: Service,
    /// Stop after this many messages (echo) or seconds (hz); until the run ends or Ctrl-C when
    /// omitted.
    #[arg(long, short = 'n', value_parser = flags::at_least_one::<u64>)]
    pub count: Option<u64>,
}

fn open(a: &EchoArgs) -> Result<Observer, CliError> {
    let info = crate::live::find(&a.run).map_err(anyhow::Error::msg)?;
    Ok(Observer::open(&info, a.service, Duration::from_secs(10))?)
}

/// True while the run's supervisor lives.
fn running(a: &EchoArgs) -> bool {
    crate::live::find(&a.run).is_ok()
}

/// `swarm echo`.
pub fn echo(a: EchoArgs) -> Result<(), CliError> {
    let obs = open(&a)?;
    let mut out = std::io::stdout().lock();
    let (mut n, mut checked) = (0u64, Instant::now());
    loop {
        for v in obs.drain()? {
            if writeln!(out, "{v}").is_err() {
                return Ok(()); // a closed pipe (`| head`) ends it quietly
            }
            n += 1;
            if a.count.is_some_and(|c| n >= c) {
                return Ok(());
            }
        }
        let _ = out.flush();
        if checked.elapsed() > Duration::from_millis(500) {
            if !running(&a) {
                return Ok(());
            }
            checked = Instant::now();
        }
        if !obs.pause(Duration::from_millis(5)) {
            return Ok(());
        }
    }
}

/// `swarm hz`: a line a second with the messages of that second.
pub fn hz(a: EchoArgs) -> Result<(), CliError> {
    let obs = open(&a)?;
    let (mut seconds, mut total) = (0u64, 0u64);
    let started = Instant::now();
    loop {
        let window = Instant::now();
        let mut n = 0u64;
        while window.elapsed() < Duration::from_secs(1) {
            n += obs.drain()?.len() as u64;
            if !obs.pause(Duration::from_millis(5)) {
                return Ok(());
            }
        }
        n += obs.drain()?.len() as u64;
        let dt = window.elapsed().as_secs_f64();
        total += n;
        seconds += 1;
        println!(
            "{:.1} Hz ({n} in {dt:.2} s; mean {:.1} Hz over {:.0} s)",
            n as f64 / dt,
            total as f64 / started.elapsed().as_secs_f64(),
            started.elapsed().as_secs_f64()
        );
        if a.count.is_some_and(|c| seconds >= c) || !running(&a) {
            return Ok(());
        }
    }
}
