//! `progress.csv`: the learning curve of a training run, a row per fitted episode, written as
//! the learner fits (through the processes, and by `swarm train --in-process --out DIR`) and
//! read by `swarm plot`, pandas or a spreadsheet.
//!
//! Every row is written and flushed as its episode is fitted, so that the file of a running or
//! crashed run is readable; a last line without its newline is a row being written, and
//! readers skip it. A learner restarted within the run continues the file at the episode its
//! checkpoint holds: the rows it fits again replace those of the learner that died, so no
//! episode appears twice and the rows stay in episode order.

use super::RunDirError;
use agents::learn::FitReport;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::path::{Path, PathBuf};

/// The header line of `progress.csv`: the columns of [`ProgressRow`], in order.
pub const PROGRESS_HEADER: &str = "episode,return,loss,samples,val_success,val_success_long,val_j_ratio,wall_s";

/// One fitted episode, as a row of `progress.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProgressRow {
    /// The episode fitted (0, 1, ...); episodes trained after it: `episode + 1`.
    pub episode: u64,
    /// Its return: the sum of its rewards (mean over the leaders).
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// The mean minibatch loss of its fit.
    pub loss: f64,
    /// Samples in the training set after it.
    pub samples: u64,
    /// Validation after this episode (every `train.validate_every` episodes and after the last;
    /// empty otherwise): the fraction of validation starts with every follower in at T.
    pub val_success: Option<f64>,
    /// The same at `train.validation_horizon`.
    pub val_success_long: Option<f64>,
    /// The validation's mean J(end)/J(0) at `train.validation_horizon`.
    pub val_j_ratio: Option<f64>,
    /// Seconds from the start of the run (through processes: since the supervisor wrote
    /// `scenario.toml`; in process: since training began) to the end of the fit, to the ms.
    pub wall_s: f64,
}

impl ProgressRow {
    /// The row of fit `f`, `wall_s` seconds into the run.
    pub fn of(f: &FitReport, wall_s: f64) -> Self {
        let v = f.validation;
        Self {
            episode: f.episode,
            episode_return: f.episode_return,
            loss: f.loss,
            samples: f.samples as u64,
            val_success: v.map(|v| v.success),
            val_success_long: v.map(|v| v.success_long),
            val_j_ratio: v.map(|v| v.j_ratio),
            wall_s: (wall_s * 1000.0).round() / 1000.0,
        }
    }
}

/// The rows of `progress.csv` text up to its first bad line, and that line's number and fault.
fn parse(text: &str) -> (Vec<ProgressRow>, Option<(u64, String)>) {
    // only whole lines: the last one may still be being written
    let whole = text.rfind('\n').map_or("", |end| &text[..=end]);
    let Some(header) = whole.lines().next() else {
        return (vec![], Some((1, "no header line".into())));
    };
    if header.trim_end() != PROGRESS_HEADER {
        return (vec![], Some((1, format!("the header is `{header}`, expected `{PROGRESS_HEADER}`"))));
    }
    let mut rows: Vec<ProgressRow> = vec![];
    let mut reader = csv::ReaderBuilder::new().has_headers(true).from_reader(whole.as_bytes());
    let headers = reader.headers().cloned().unwrap_or_default();
    for (i, record) in reader.records().enumerate() {
        let at = |p: Option<&csv::Position>| p.map_or(i as u64 + 2, |p| p.line());
        let (line, read) = match record {
            Ok(r) => (at(r.position()), r.deserialize::<ProgressRow>(Some(&headers))),
            Err(e) => (at(e.position()), Err(e)),
        };
        let row = match read {
            Ok(row) => row,
            Err(e) => return (rows, Some((line, e.kind_message()))),
        };
        if let Some(last) = rows.last().filter(|last| row.episode <= last.episode) {
            let why = format!("episode {} after episode {}: rows must be in episode order, each once", row.episode, last.episode);
            return (rows, Some((line, why)));
        }
        rows.push(row);
    }
    (rows, None)
}

/// What a csv error says, without the position (the caller names the line).
trait KindMessage {
    fn kind_message(&self) -> String;
}

impl KindMessage for csv::Error {
    fn kind_message(&self) -> String {
        match self.kind() {
            csv::ErrorKind::Deserialize { err, .. } => match err.field() {
                Some(k) => format!("column {}: {}", k + 1, err.kind()),
                None => err.kind().to_string(),
            },
            csv::ErrorKind::UnequalLengths { expected_len, len, .. } => format!("{len} columns, expected {expected_len}"),
            _ => self.to_string(),
        }
    }
}

/// Reads `progress.csv` at `path`: its rows, or an error naming the file and the bad line.
pub fn read_progress(path: &Path) -> Result<Vec<ProgressRow>, RunDirError> {
    let text = std::fs::read_to_string(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => RunDirError::Missing(path.to_path_buf()),
        _ => RunDirError::Io { what: "read", path: path.to_path_buf(), source },
    })?;
    match parse(&text) {
        (rows, None) => Ok(rows),
        (_, Some((line, why))) => Err(RunDirError::Malformed { path: path.to_path_buf(), why: format!("line {line}: {why}") }),
    }
}

/// `progress.csv` being written: a row per fitted episode, each flushed as it is written.
#[derive(Debug)]
pub struct ProgressLog {
    path: PathBuf,
    out: csv::Writer<File>,
    /// The episode the next row must be past.
    last: Option<u64>,
}

impl ProgressLog {
    /// Opens `path` for a learner whose next fit is episode `from`: the rows of episodes before
    /// it that the file holds (written by a learner of this run that died) are kept, every
    /// later row (which this learner fits again) is dropped, then rows are appended.
    pub fn open(path: &Path, from: u64) -> Result<Self, RunDirError> {
        let io = |what: &'static str| move |source| RunDirError::Io { what, path: path.to_path_buf(), source };
        let old = std::fs::read_to_string(path).unwrap_or_default();
        let kept: Vec<ProgressRow> = parse(&old).0.into_iter().take_while(|r| r.episode < from).collect();
        let mut start = csv::WriterBuilder::new().has_headers(false).from_writer(format!("{PROGRESS_HEADER}\n").into_bytes());
        for r in &kept {
            start.serialize(r).map_err(std::io::Error::other).map_err(io("write"))?;
        }
        super::RunDir::write(path, &start.into_inner().map_err(|e| e.into_error()).map_err(io("write"))?)?;
        let file = File::options().append(true).open(path).map_err(io("open"))?;
        let out = csv::WriterBuilder::new().has_headers(false).from_writer(file);
        Ok(Self { path: path.to_path_buf(), out, last: kept.last().map(|r| r.episode) })
    }

    /// Appends `row` and flushes it to the file; a row not past the last one is refused
    /// (the learner fits in episode order, so that would be a bug).
    pub fn push(&mut self, row: &ProgressRow) -> Result<(), RunDirError> {
        if self.last.is_some_and(|last| row.episode <= last) {
            let why = format!("episode {} written after episode {}", row.episode, self.last.unwrap_or_default());
            return Err(RunDirError::Malformed { path: self.path.clone(), why });
        }
        let io = |source| RunDirError::Io { what: "write", path: self.path.clone(), source };
        self.out.serialize(row).map_err(std::io::Error::other).map_err(io)?;
        self.out.flush().map_err(io)?;
        self.last = Some(row.episode);
        Ok(())
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn row(episode: u64, validated: bool) -> ProgressRow {
        let v = |x: f64| validated.then_some(x);
        ProgressRow {
            episode,
            episode_return: 0.1 * episode as f64 - 1.0 / 3.0,
            loss: 1e-3 / (episode + 1) as f64,
            samples: 40 * episode,
            val_success: v(0.25),
            val_success_long: v(0.5),
            val_j_ratio: v(0.125),
            wall_s: episode as f64 * 0.25,
        }
    }

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("swarm-progress-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("progress.csv")
    }

    #[test]
    fn rows_round_trip_bit_for_bit_with_empty_validation_cells() {
        let path = temp("round");
        let mut log = ProgressLog::open(&path, 0).unwrap();
        let rows: Vec<ProgressRow> = (0..6).map(|e| row(e, e % 3 == 2)).collect();
        for r in &rows {
            log.push(r).unwrap();
        }
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().next(), Some(PROGRESS_HEADER));
        assert_eq!(text.lines().nth(1), Some("0,-0.3333333333333333,0.001,0,,,,0.0"));
        assert_eq!(read_progress(&path).unwrap(), rows);
        assert!(log.push(&row(5, false)).is_err(), "a row out of order is refused");
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_restarted_writer_drops_the_rows_it_fits_again_and_a_torn_last_line() {
        let path = temp("restart");
        let mut log = ProgressLog::open(&path, 0).unwrap();
        for e in 0..8 {
            log.push(&row(e, false)).unwrap();
        }
        drop(log);
        // a learner killed while it wrote episode 8's row
        let mut f = File::options().append(true).open(&path).unwrap();
        f.write_all(b"8,0.5,0.0").unwrap();
        assert_eq!(read_progress(&path).unwrap().len(), 8, "the torn line is a row being written");
        // its successor resumes from the checkpoint at episode 5
        let mut log = ProgressLog::open(&path, 5).unwrap();
        for e in 5..10 {
            log.push(&row(e, false)).unwrap();
        }
        let episodes: Vec<u64> = read_progress(&path).unwrap().iter().map(|r| r.episode).collect();
        assert_eq!(episodes, (0..10).collect::<Vec<_>>());
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_malformed_file_is_refused_with_its_line() {
        let path = temp("bad");
        let good = format!("{PROGRESS_HEADER}\n0,1.0,0.5,10,,,,0.1\n");
        let cases = [
            (format!("{good}1,1.0,zero,10,,,,0.2\n"), "line 3: column 3"),
            (format!("{good}1,1.0,0.5\n"), "line 3: 3 columns, expected 8"),
            (format!("{good}0,1.0,0.5,10,,,,0.2\n"), "line 3: episode 0 after episode 0"),
            ("episode,return\n0,1\n".to_string(), "line 1: the header is `episode,return`"),
            (String::new(), "line 1: no header line"),
        ];
        for (text, want) in cases {
            std::fs::write(&path, &text).unwrap();
            let e = read_progress(&path).unwrap_err().to_string();
            assert!(e.contains("progress.csv is malformed") && e.contains(want), "{text:?}: {e}");
        }
        let e = read_progress(&path.with_file_name("none.csv")).unwrap_err();
        assert!(matches!(e, RunDirError::Missing(_)), "{e}");
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }
}
