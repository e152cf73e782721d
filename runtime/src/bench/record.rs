//! The recorder's cost: the same runs with the recorder off and on, interleaved.

use super::{median, recorded};
use crate::rundir::RecordingStats;
use agents::model::{HerdingParams, Rng};
use agents::nets::QNet;
use anyhow::anyhow;

/// The recorder's cost, recorder off and on in the same session, runs interleaved: the tick
/// latency of an evaluation run (the paper's arena, greedy on a Q-network so that every tick
/// draws eight valued arrows) and the throughput of a training run through the processes.
pub fn record(ticks: usize, episodes: usize, repeats: usize) -> anyhow::Result<()> {
    // long: two interleaved series (evaluation, training) and their table, printed in order
    let exe = std::env::current_exe().map_err(|e| anyhow!("cannot find the swarm binary: {e}"))?;
    let recorder = exe.with_file_name("swarm-recorder");
    if !recorder.is_file() {
        return Err(anyhow!("no recorder at {}: build it first (cargo build --release --workspace)", recorder.display()));
    }
    let repeats = repeats.max(1);
    // an untrained network of the paper's shape: its values are as good as any for drawing
    let qfile = std::env::temp_dir().join(format!("swarm-bench-record-{}-q.json", std::process::id()));
    let p = HerdingParams::default();
    let model = agents::nets::QModel {
        net: agents::nets::QFunction::Paper(QNet::random(p.input_len(), 10, &mut Rng::new(3))),
        followers: p.followers,
        leaders: p.leaders,
        sort_followers: false,
    };
    model.save(&qfile)?;
    let mut eval = crate::scenario::Scenario { name: "bench-record".into(), ..Default::default() };
    eval.run.policy = agents::policy::PolicySpec::QFile(qfile.clone());
    eval.run.episodes = ticks.div_ceil(eval.herding.horizon).max(1);
    println!("recorder overhead: {repeats} x (off, on), interleaved; {} ticks per run", eval.run.episodes * eval.herding.horizon);
    println!();
    println!("| run | recorder | tick p50 (us) | tick p99 (us) | whole tick p50 (us) | recording (MiB) | recorder CPU (ms) | frames skipped | states lost | metrics lost |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let (mut off50, mut on50, mut offtot, mut ontot) = (vec![], vec![], vec![], vec![]);
    let mut bar = crate::progress::Progress::new(2 * repeats as u64, "runs");
    for r in 0..repeats {
        for record in [false, true] {
            bar.update((2 * r + usize::from(record)) as u64, "evaluation");
            let (sm, bytes) = recorded(&exe, eval.clone(), record, &format!("eval-{r}-{record}"))?;
            let (p50, p99, tot) = (sm.tick_latency_us.p50, sm.tick_latency_us.p99, sm.tick_total_us.p50);
            let rec = sm.recorder.clone();
            let f = |v: fn(&RecordingStats) -> String| rec.as_ref().map_or_else(|| "-".to_string(), v);
            println!(
                "| {r} | {} | {p50:.1} | {p99:.1} | {tot:.1} | {:.2} | {} | {} | {} | {} |",
                if record { "on" } else { "off" },
                bytes as f64 / (1 << 20) as f64,
                f(|r| r.cpu_ms.map_or("-".into(), |c| c.to_string())),
                f(|r| r.frames_skipped.to_string()),
                f(|r| r.states_lost.to_string()),
                f(|r| r.metrics_lost.to_string())
            );
            if record {
                on50.push(p50);
                ontot.push(tot);
            } else {
                off50.push(p50);
                offtot.push(tot);
            }
        }
    }
    let _ = std::fs::remove_file(&qfile);
    let (a, b) = (median(&mut off50), median(&mut on50));
    let (c, d) = (median(&mut offtot), median(&mut ontot));
    println!();
    println!("tick p50, median of runs: off {a:.1} us, on {b:.1} us: on/off = {:.3} (target <= 1.10)", b / a);
    println!("whole tick p50, median of runs: off {c:.1} us, on {d:.1} us: on/off = {:.3}", d / c);
    // training throughput: the paper's protocol through the processes, B = 1
    let mut train = crate::scenario::Scenario { name: "bench-record-train".into(), ..Default::default() };
    train.train.episodes = episodes;
    train.run.training = true;
    train.run.engine = crate::scenario::Engine::Ideal;
    train.run.tick_deadline_ms = 600_000;
    train.run.trace_every = 100;
    train.run.record_every = 100;
    println!();
    println!("training {episodes} episodes through the processes (B = 1, ideal engine), recorder off and on:");
    println!();
    println!("| run | recorder | wall (s) | transitions/s | recording (MiB) | learner rows | metrics lost |");
    println!("|---|---|---|---|---|---|---|");
    let (mut off_rate, mut on_rate) = (vec![], vec![]);
    let mut bar = crate::progress::Progress::new(2 * repeats as u64, "runs");
    for r in 0..repeats {
        for record in [false, true] {
            bar.update((2 * r + usize::from(record)) as u64, "training");
            let (sm, bytes) = recorded(&exe, train.clone(), record, &format!("train-{r}-{record}"))?;
            let rate = sm.transitions_received as f64 / sm.wall_s;
            let rec = sm.recorder.clone();
            let f = |v: fn(&RecordingStats) -> String| rec.as_ref().map_or_else(|| "-".to_string(), v);
            println!(
                "| {r} | {} | {:.2} | {rate:.0} | {:.2} | {} | {} |",
                if record { "on" } else { "off" },
                sm.wall_s,
                bytes as f64 / (1 << 20) as f64,
                f(|r| r.learner_updates.to_string()),
                f(|r| r.metrics_lost.to_string())
            );
            if record {
                on_rate.push(rate)
            } else {
                off_rate.push(rate)
            }
        }
    }
    let (a, b) = (median(&mut off_rate), median(&mut on_rate));
    println!();
    println!("training throughput, median of runs: off {a:.0}, on {b:.0} transitions/s: on/off = {:.3}", b / a);
    Ok(())
}
