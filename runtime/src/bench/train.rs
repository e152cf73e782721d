//! Training through the processes against the in-process driver, with the weights compared.

use super::supervised;
use anyhow::anyhow;
use std::time::Instant;

/// The default protocol through the processes beside the in-process driver, B = 1, 4 (the
/// default) and 32.
pub fn train(episodes: usize) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    println!("| arenas B | in process (s) | through processes (s) | ratio | transitions/s through processes | same weights |");
    println!("|---|---|---|---|---|---|");
    let mut csv = vec![];
    let mut bar = crate::progress::Progress::new(3, "configurations");
    for (done, arenas) in [1usize, 4, 32].into_iter().enumerate() {
        bar.update(done as u64, &format!("B = {arenas}"));
        let mut s = crate::scenario::Scenario { name: format!("bench-train-b{arenas}"), ..Default::default() };
        s.train.episodes = episodes;
        s.train.arenas = arenas;
        s.run.arenas = arenas;
        s.run.training = true;
        s.run.engine = crate::scenario::Engine::Ideal;
        s.run.tick_deadline_ms = 600_000;
        s.run.trace_every = 100;
        s.run.record = false;
        let t0 = Instant::now();
        let inproc = agents::learn::train_in_process(&s.herding, &s.train, s.seed, arenas, |_| {});
        let inproc_s = t0.elapsed().as_secs_f64();
        let (sm, through) = supervised(&exe, s, &format!("train-{arenas}"), |sm| {
            let q = sm.qnet.as_ref().ok_or_else(|| anyhow!("no Q-network written"))?;
            agents::nets::QModel::load(q).map_err(anyhow::Error::from)
        })?;
        let same = through == inproc.model();
        let rate = sm.transitions_received as f64 / sm.wall_s;
        println!(
            "| {arenas} | {inproc_s:.2} | {:.2} | {:.2} | {rate:.0} | {} |",
            sm.wall_s,
            sm.wall_s / inproc_s,
            if same { "yes, bit for bit" } else { "NO" }
        );
        csv.push(format!("{arenas},{episodes},{inproc_s},{},{rate},{same}", sm.wall_s));
        bar.update(done as u64 + 1, "");
    }
    eprintln!("csv: arenas,episodes,in_process_s,processes_s,transitions_per_s,same_weights");
    for c in csv {
        eprintln!("csv: {c}");
    }
    Ok(())
}
