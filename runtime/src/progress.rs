//! Progress of a long job on stderr: an `indicatif` bar on a terminal, a plain line every 5 %
//! otherwise (CI logs, pipes).

use std::io::{IsTerminal, Write};
use std::time::Instant;

/// A progress display of `total` units of work.
pub struct Progress {
    total: u64,
    bar: Option<indicatif::ProgressBar>,
    last_line: u64,
    start: Instant,
    what: String,
}

impl Progress {
    /// A display of `total` units of `what` (`episodes`, `ticks`) on stderr.
    pub fn new(total: u64, what: &str) -> Self {
        let total = total.max(1);
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(total);
            let style = indicatif::ProgressStyle::with_template(&format!(
                "{{bar:30}} {{pos}}/{{len}} {what} {{msg}} ({{elapsed_precise}}, {{eta}} left)"
            ))
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
            b.set_style(style);
            b
        });
        Self { total, bar, last_line: 0, start: Instant::now(), what: what.into() }
    }

    /// Shows that `done` units are done, with a free-form status.
    pub fn update(&mut self, done: u64, status: &str) {
        match &self.bar {
            Some(b) => {
                b.set_position(done);
                b.set_message(status.to_string());
                if done >= self.total {
                    b.finish();
                }
            }
            None => {
                let step = (self.total / 20).max(1);
                if done / step > self.last_line || done == self.total {
                    self.last_line = done / step;
                    let mut err = std::io::stderr().lock();
                    let _ = writeln!(err, "{done}/{} {} {status} ({:.1} s)", self.total, self.what, self.start.elapsed().as_secs_f64());
                }
            }
        }
    }

    /// Removes the bar (a job that ended early).
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.abandon();
        }
    }
}
