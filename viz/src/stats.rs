//! What the recorder counts, and the statistics file it writes next to the recording
//! (`<recording>.stats.json`). The types read the file back: `serde_json::from_str::<StatsFile>`.
//! This module depends on nothing else of the recorder.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// What the recorder saw and did. The JSON keys are the field names.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecorderStats {
    /// States received (including the stop).
    pub states: u64,
    /// Visual frames logged (one per arena and state of a traced episode).
    pub frames: u64,
    /// Visual frames of traced episodes not drawn because the recording thread was behind and
    /// newer states of the same hand-over were pending.
    pub frames_skipped: u64,
    /// States that never reached the recorder (its buffer overflowed), from gaps in the episode
    /// ticks.
    pub states_lost: u64,
    /// States the recorder received but dropped: its backlog was full (the recording thread,
    /// at its low priority, got too little CPU).
    pub states_dropped: u64,
    /// Leader commands drawn as heading arrows (one per leader, arena and tick).
    pub heading_sets: u64,
    /// Heading sets of drawn frames never drawn: the leader's command did not reach the
    /// recorder (its buffer overflowed) or came too late.
    pub heading_sets_missing: u64,
    /// States, commands, metrics, learner progress or supervisor events of another version
    /// or layout, ignored.
    pub bad_messages: u64,
    /// Arena-episodes that started (from the metrics).
    pub episodes_started: u64,
    /// A stop state was seen.
    pub stopped: bool,
    /// Metrics samples received (one per state).
    pub metrics: u64,
    /// Metrics samples that never reached the recorder (gaps in the ticks): 0 unless it fell
    /// [`runtime::msg::METRICS_DEPTH`] ticks behind.
    pub metrics_lost: u64,
    /// Learner progress messages recorded (one per fitted episode).
    pub learner_updates: u64,
    /// Supervisor events recorded.
    pub events: u64,
    /// rerun's error when the last flush did not reach every sink: a viewer (`--viewer`,
    /// `--connect`) that is gone or never listened. The file is written all the same.
    pub flush_error: Option<String>,
}

impl RecorderStats {
    /// The statistics as JSON (keys in alphabetical order).
    pub fn to_json(&self) -> serde_json::Value {
        // numbers, flags and an optional string: serialising them cannot fail
        serde_json::to_value(self).expect("the recorder's statistics serialise to JSON")
    }

    /// True when some visual frames or metrics are not in the recording: skipped, lost or
    /// dropped (the summary line is then a warning).
    pub fn incomplete(&self) -> bool {
        self.frames_skipped + self.states_lost + self.states_dropped + self.metrics_lost > 0
    }

    /// The summary line the recorder logs at the end.
    pub fn summary(&self) -> String {
        format!(
            "recorder summary: {} metrics samples, {} lost; {} states, {} frames drawn, {} frames skipped (recorder behind), {} states lost (buffer overflow), {} states dropped (backlog full), {} heading sets, {} missing, {} learner updates, {} supervisor events, {} bad messages{}",
            self.metrics,
            self.metrics_lost,
            self.states,
            self.frames,
            self.frames_skipped,
            self.states_lost,
            self.states_dropped,
            self.heading_sets,
            self.heading_sets_missing,
            self.learner_updates,
            self.events,
            self.bad_messages,
            if self.stopped { "" } else { "; no stop state seen" }
        )
    }
}

/// Why the recorder's draining loop ended (in JSON, the variant's name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Ending {
    /// The world sent its stop state.
    Stop,
    /// SIGINT or SIGTERM.
    Terminated,
    /// The world's publisher is gone without a stop state.
    WorldGone,
    /// The process that started the recorder is gone.
    Orphaned,
}

/// The content of `<recording>.stats.json`: the [`RecorderStats`] keys, plus `ending` and
/// `cpu_ms`, pretty-printed with the keys in alphabetical order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatsFile {
    /// What the recorder counted.
    #[serde(flatten)]
    pub recorder: RecorderStats,
    /// How the recorder ended.
    pub ending: Ending,
    /// CPU time of the whole process (every thread), milliseconds to one decimal; `null` when
    /// the system did not tell.
    pub cpu_ms: Option<f64>,
}

impl StatsFile {
    /// The statistics of a recorder that ended with `ending`, its CPU time taken now.
    pub fn now(recorder: RecorderStats, ending: Ending) -> Self {
        let ms = (cpu_ms() * 10.0).round() / 10.0;
        Self { recorder, ending, cpu_ms: Some(ms).filter(|v| v.is_finite()) }
    }

    /// The file's text.
    pub fn to_text(&self) -> String {
        // through a `Value`, whose map keeps its keys sorted: the order the file has always had
        // (the flattened struct would otherwise come out in field order)
        let json = serde_json::to_value(self).expect("the recorder's statistics serialise to JSON");
        format!("{json:#}\n")
    }

    /// Writes the file at `path`.
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        std::fs::write(path, self.to_text())
    }
}

/// CPU time this process used so far (every thread, user and system), milliseconds; NaN when
/// the system does not tell.
pub fn cpu_ms() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return f64::NAN;
    }
    let ms = |t: libc::timeval| t.tv_sec as f64 * 1e3 + t.tv_usec as f64 / 1e3;
    ms(u.ru_utime) + ms(u.ru_stime)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> RecorderStats {
        RecorderStats {
            states: 27,
            frames: 52,
            frames_skipped: 3,
            states_lost: 1,
            states_dropped: 0,
            heading_sets: 96,
            heading_sets_missing: 2,
            bad_messages: 4,
            episodes_started: 5,
            stopped: true,
            metrics: 28,
            metrics_lost: 6,
            learner_updates: 7,
            events: 8,
            flush_error: Some("gone".into()),
        }
    }

    /// The JSON the recorder wrote before these types existed, built key by key.
    fn by_hand(s: &RecorderStats) -> serde_json::Value {
        serde_json::json!({
            "states": s.states,
            "frames": s.frames,
            "frames_skipped": s.frames_skipped,
            "states_lost": s.states_lost,
            "states_dropped": s.states_dropped,
            "heading_sets": s.heading_sets,
            "heading_sets_missing": s.heading_sets_missing,
            "bad_messages": s.bad_messages,
            "episodes_started": s.episodes_started,
            "stopped": s.stopped,
            "metrics": s.metrics,
            "metrics_lost": s.metrics_lost,
            "learner_updates": s.learner_updates,
            "events": s.events,
            "flush_error": s.flush_error,
        })
    }

    #[test]
    fn the_stats_serialise_as_they_always_did() {
        for s in [sample(), RecorderStats::default()] {
            assert_eq!(s.to_json().to_string(), by_hand(&s).to_string());
        }
    }

    #[test]
    fn the_file_is_byte_for_byte_the_old_one() {
        for (cpu, ending) in [(Some(23.9), Ending::Stop), (None, Ending::WorldGone), (Some(1200.0), Ending::Orphaned)] {
            let file = StatsFile { recorder: sample(), ending, cpu_ms: cpu };
            let mut old = by_hand(&file.recorder);
            old["ending"] = serde_json::Value::String(format!("{ending:?}"));
            old["cpu_ms"] = serde_json::json!(cpu.unwrap_or(f64::NAN));
            assert_eq!(file.to_text(), format!("{old:#}\n"));
        }
    }

    #[test]
    fn the_file_reads_back() {
        let file = StatsFile { recorder: sample(), ending: Ending::Terminated, cpu_ms: Some(12.5) };
        let text = file.to_text();
        assert!(text.starts_with("{\n  \"bad_messages\": 4,\n  \"cpu_ms\": 12.5,\n  \"ending\": \"Terminated\",\n"), "{text}");
        assert_eq!(serde_json::from_str::<StatsFile>(&text).expect("the file parses"), file);
        let none = StatsFile { recorder: RecorderStats::default(), ending: Ending::Stop, cpu_ms: None };
        assert_eq!(serde_json::from_str::<StatsFile>(&none.to_text()).expect("the file parses"), none);
    }

    /// The supervisor reads the file as `runtime::rundir::RecordingStats`: the two agree.
    #[test]
    fn the_supervisor_reads_what_the_recorder_writes() {
        let file = StatsFile { recorder: sample(), ending: Ending::WorldGone, cpu_ms: Some(12.5) };
        let read: runtime::rundir::RecordingStats = serde_json::from_str(&file.to_text()).expect("the run folder's type reads it");
        let s = sample();
        assert_eq!(
            (read.states, read.frames, read.frames_skipped, read.states_lost, read.states_dropped, read.heading_sets),
            (s.states, s.frames, s.frames_skipped, s.states_lost, s.states_dropped, s.heading_sets)
        );
        assert_eq!((read.heading_sets_missing, read.bad_messages, read.episodes_started, read.stopped), (2, 4, 5, true));
        assert_eq!((read.metrics, read.metrics_lost, read.learner_updates, read.events), (28, 6, 7, 8));
        assert_eq!((read.flush_error.as_deref(), read.ending.as_str(), read.cpu_ms), (Some("gone"), "WorldGone", Some(12.5)));
        let none = StatsFile { recorder: RecorderStats::default(), ending: Ending::Stop, cpu_ms: None };
        let read: runtime::rundir::RecordingStats = serde_json::from_str(&none.to_text()).expect("null CPU time reads");
        assert_eq!(read.cpu_ms, None);
    }

    #[test]
    fn the_cpu_time_is_rounded_to_a_tenth() {
        let f = StatsFile::now(RecorderStats::default(), Ending::Stop);
        let ms = f.cpu_ms.expect("getrusage works here");
        assert!(ms >= 0.0 && (ms * 10.0 - (ms * 10.0).round()).abs() < 1e-9, "{ms}");
    }

    #[test]
    fn summary_and_completeness() {
        let s = sample();
        assert!(s.incomplete());
        assert!(!RecorderStats { stopped: true, ..Default::default() }.incomplete());
        assert!(s.summary().starts_with("recorder summary: 28 metrics samples, 6 lost; 27 states, 52 frames drawn, 3 frames skipped"));
        assert!(s.summary().ends_with("8 supervisor events, 4 bad messages"));
        assert!(RecorderStats::default().summary().ends_with("0 bad messages; no stop state seen"));
    }
}
