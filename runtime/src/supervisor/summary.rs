//! The end of a run: its summary from what the processes wrote into the run folder, and the
//! namespace cleaned up.

use super::memory;
use super::running::Running;
use super::spawn::describe;
use super::Failure;
use crate::rundir::{metrics_of, LearnerStats, ProcessRecord, RecordingStats, RobotStats, RunDir, Summary, WorldStats};
use crate::scenario::Scenario;
use crate::transport::Namespace;
use std::path::PathBuf;

impl Running {
    /// The summary from what the processes wrote into the run folder; cleans the namespace up.
    pub(super) fn summarize(
        &mut self,
        s: &Scenario,
        dir: &RunDir,
        ns: &Namespace,
        recording: Option<PathBuf>,
        recorder: Option<RecordingStats>,
    ) -> Summary {
        let stats: WorldStats = RunDir::read_or_default(&dir.world_stats());
        let learner: LearnerStats = RunDir::read_or_default(&dir.learner_stats());
        let robot_stats: Vec<RobotStats> =
            (0..s.herding.leaders + s.herding.followers).filter_map(|i| RunDir::read_json(&dir.robot_stats(i)).ok()).collect();
        // per leader: what each leader process wrote (0 for one that wrote nothing), what the
        // learner counted from it
        let sent_per_leader: Vec<u64> = (0..s.herding.leaders)
            .map(|i| RunDir::read_json::<RobotStats>(&dir.robot_stats(i)).map_or(0, |r| r.transitions_sent))
            .collect();
        // memory as every robot measured it when the world said stop; else the live samples
        let at_stop: Vec<(f64, f64)> = robot_stats.iter().filter_map(|r| Some((r.rss_kib?, r.pss_kib?))).collect();
        let memory = memory::mean_mib(&at_stop).or(self.memory.mean_mib);
        // followers send no transitions: summing over every robot is summing over the leaders
        let transitions_sent: u64 = robot_stats.iter().map(|r| r.transitions_sent).sum();
        let transitions_resent: u64 = robot_stats.iter().map(|r| r.transitions_resent).sum();
        let transitions_received: u64 = learner.transitions_received.iter().sum();
        if s.run.training && self.failure.is_none() {
            let received_per_leader = |i: usize| learner.transitions_received.get(i).copied().unwrap_or(0);
            if let Some(i) = (0..s.herding.leaders).find(|&i| sent_per_leader[i] != received_per_leader(i)) {
                self.failure = Some(Failure::TransitionsLost { leader: i, sent: sent_per_leader[i], received: received_per_leader(i) });
            } else if transitions_sent != transitions_received {
                self.failure =
                    Some(Failure::TransitionsLost { leader: usize::MAX, sent: transitions_sent, received: transitions_received });
            }
        }
        // an observer still subscribed (`swarm top`) leaves on the world's stop: 2 s for it to go
        let shm_left = match ns.remove_all_within(std::time::Duration::from_secs(2)) {
            Ok(_) => ns.shm_files(),
            Err(alive) => {
                let mut v = ns.shm_files();
                v.push(format!("({alive} nodes still alive)"));
                v
            }
        };
        if !shm_left.is_empty() {
            eprintln!("swarm: WARNING: the run's shared memory could not be fully removed: {}", shm_left.join(", "));
        }
        Summary {
            status: self.failure.as_ref().map_or_else(|| "ok".into(), |f| f.to_string()),
            run_dir: dir.path().to_path_buf(),
            service_prefix: String::new(),
            namespace: String::new(),
            processes: self
                .procs
                .iter()
                .map(|p| ProcessRecord {
                    role: p.role.into(),
                    id: p.id,
                    pid: p.child.id(),
                    host: p.child.host().map(String::from),
                    exit: describe(p.status),
                })
                .collect(),
            ticks: stats.ticks,
            rounds: stats.rounds,
            arenas: s.run.arenas,
            deadline_misses: stats.deadline_misses,
            rejected_commands: stats.rejected_commands,
            tick_latency_us: stats.tick_latency_us,
            tick_total_us: stats.tick_total_us,
            metrics: metrics_of(&stats),
            wall_s: 0.0,
            shm_left,
            transitions_sent,
            transitions_received,
            transitions_sent_per_leader: sent_per_leader,
            transitions_received_per_leader: learner.transitions_received.clone(),
            transitions_refused: learner.refused,
            episodes_fitted: learner.episodes_fitted,
            qnet: learner.qnet.clone(),
            checkpoint: learner.checkpoints.last().cloned(),
            restarts: self.restarts,
            events: vec![],
            stale_commands: stats.stale_commands,
            rss_mib: memory.map(|m| m.0),
            pss_mib: memory.map(|m| m.1),
            transitions_resent,
            recording,
            recording_note: std::mem::take(&mut self.recording_note),
            recorder,
        }
    }
}
