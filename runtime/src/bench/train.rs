//! Training through the processes against the in-process driver, with the weights compared.

use super::supervised;
use crate::scenario::{Engine, Scenario};
use anyhow::anyhow;
use std::time::Instant;

/// The default protocol through the processes beside the in-process driver: in the point
/// world at B = 1, 4 (the default) and 32, and in the rapier world of discs at B = 4, at the
/// run's 10 substeps and at the team recipes' coarser 3 of one solver iteration; each disc
/// time also as a multiple of the point world's at the same B. With `scenario`, that
/// scenario's training instead (its network, validations, arenas and training substeps), in
/// points and in discs.
pub fn train(episodes: usize, scenario: Option<Scenario>) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    println!("{episodes} episodes, {} thread(s) for the in-process arenas and the validations", rayon::current_num_threads());
    println!(
        "| world | arenas B | in process (s) | through processes (s) | ratio | transitions/s through processes | same weights | in process / points | through processes / points |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut csv = vec![];
    let (base, configs) = match scenario {
        Some(s) => {
            let b = s.train.arenas;
            let own = (s.run.train_substeps, s.run.train_solver_iterations);
            (s, vec![(Engine::Ideal, b, own), (Engine::Rapier, b, own)])
        }
        None => (
            Scenario::default(),
            vec![
                (Engine::Ideal, 1usize, (0, 0)),
                (Engine::Ideal, 4, (0, 0)),
                (Engine::Ideal, 32, (0, 0)),
                (Engine::Rapier, 4, (0, 0)),
                (Engine::Rapier, 4, (3, 1)),
            ],
        ),
    };
    let mut bar = crate::progress::Progress::new(configs.len() as u64, "configurations");
    let (mut points_s, mut points_proc_s) = (std::collections::BTreeMap::new(), std::collections::BTreeMap::new());
    for (done, (engine, arenas, (substeps, iterations))) in configs.into_iter().enumerate() {
        bar.update(done as u64, &format!("{engine:?}, B = {arenas}"));
        let mut s = Scenario { name: format!("bench-train-{}-{engine:?}-b{arenas}-s{substeps}", base.name).to_lowercase(), ..base.clone() };
        s.train.episodes = episodes;
        s.train.arenas = arenas;
        // from random weights in both worlds, so that they train alike
        s.train.init = None;
        s.run.arenas = arenas;
        s.run.training = true;
        s.run.engine = engine;
        s.run.train_engine = engine;
        s.run.collisions = true;
        s.run.train_substeps = substeps;
        s.run.train_solver_iterations = iterations;
        s.run.tick_deadline_ms = 600_000;
        s.run.trace_every = 100;
        s.run.record = false;
        let t0 = Instant::now();
        let worlds = s.worlds();
        let learner = agents::learn::Learner::new(s.herding.clone(), s.train.clone(), s.seed).with_worlds(worlds.clone());
        let inproc = agents::learn::continue_in_process(learner, episodes as u64, s.seed, arenas, |_| {});
        let inproc_s = t0.elapsed().as_secs_f64();
        if engine == Engine::Ideal {
            points_s.insert(arenas, inproc_s);
        }
        let vs_points = points_s.get(&arenas).map_or("-".to_string(), |p| format!("{:.2}", inproc_s / p));
        let (sm, through) = supervised(&exe, s, &format!("train-{arenas}"), |sm| {
            let q = sm.qnet.as_ref().ok_or_else(|| anyhow!("no Q-network written"))?;
            agents::nets::QModel::load(q).map_err(anyhow::Error::from)
        })?;
        let same = through == inproc.model();
        let rate = sm.transitions_received as f64 / sm.wall_s;
        if engine == Engine::Ideal {
            points_proc_s.insert(arenas, sm.wall_s);
        }
        let proc_vs_points = points_proc_s.get(&arenas).map_or("-".to_string(), |p| format!("{:.2}", sm.wall_s / p));
        println!(
            "| {} | {arenas} | {inproc_s:.2} | {:.2} | {:.2} | {rate:.0} | {} | {vs_points} | {proc_vs_points} |",
            worlds.name(),
            sm.wall_s,
            sm.wall_s / inproc_s,
            if same { "yes, bit for bit" } else { "NO" }
        );
        csv.push(format!("{},{arenas},{episodes},{inproc_s},{},{rate},{same}", worlds.name().replace(',', ";"), sm.wall_s));
        bar.update(done as u64 + 1, "");
    }
    eprintln!("csv: world,arenas,episodes,in_process_s,processes_s,transitions_per_s,same_weights");
    for c in csv {
        eprintln!("csv: {c}");
    }
    Ok(())
}
