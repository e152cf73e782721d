//! The recorder against a real run: real world and robot processes over iceoryx2, real
//! `swarm-recorder` processes, and the recordings read back by the real `rerun` command line.

mod harness;
use harness::*;
use runtime::scenario::Scenario;
use std::collections::HashMap;
use std::time::Duration;

const LEADERS: usize = 2;
const FOLLOWERS: usize = 3;
const ARENAS: usize = 2;
const ROUNDS: u64 = 2;
const HORIZON: u64 = 12;

fn small_scenario() -> Scenario {
    // few robots so that rerun prints every instance of a row unshortened
    let text = format!(
        "name = \"viz\"\nseed = 11\n[herding]\nleaders = {LEADERS}\nfollowers = {FOLLOWERS}\nhorizon = {HORIZON}\n\
         [run]\npolicy = \"greedy\"\narenas = {ARENAS}\nepisodes = {ROUNDS}\n"
    );
    Scenario::from_toml(&text, "test").unwrap()
}

fn stats_of(path: &std::path::Path) -> serde_json::Value {
    let p = path.with_extension("stats.json");
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn count(v: &serde_json::Value, k: &str) -> usize {
    v[k].as_u64().unwrap_or_else(|| panic!("no {k} in {v}")) as usize
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * (1.0 + b.abs())
}

/// The rows of `entity` on the `tick` timeline (its static row left out).
fn rows(all: &HashMap<String, Vec<Row>>, entity: &str) -> Vec<Row> {
    all.get(entity).map(|r| r.iter().filter(|r| r.contains_key("tick")).cloned().collect()).unwrap_or_default()
}

/// The static row of `entity`.
fn static_row(all: &HashMap<String, Vec<Row>>, entity: &str) -> Row {
    let rows: Vec<&Row> = all.get(entity).map(|r| r.iter().filter(|r| !r.contains_key("tick")).collect()).unwrap_or_default();
    assert_eq!(rows.len(), 1, "one static row of {entity}: {rows:?}");
    rows[0].clone()
}

/// The metrics (from the world's deep `metrics` service) are all there, exactly. The visual
/// frames come from the 4-deep state service: on an overloaded machine the recorder's draining
/// thread can fall behind it and lose states; those are counted (`states_lost`) and the frames
/// are checked against what arrived.
#[test]
fn records_a_real_run_and_rerun_reads_it_back() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    let dir = temp_dir("record");
    let run = Run::new(&dir, small_scenario());
    let full = dir.join("recording.rrd");
    let sparse = dir.join("sparse.rrd");
    let outputs = run.run_all(&[
        ("recorder-full", vec![]),
        ("recorder-sparse", vec!["--trajectory-every".into(), "2".into(), "--out".into(), sparse.display().to_string()]),
    ]);
    let ws = run.world_stats();
    assert_eq!(ws["ticks"], ROUNDS * HORIZON);
    assert_eq!(ws["deadline_misses"], 0);
    for out in &outputs {
        assert!(out.iter().any(|l| l.starts_with("swarm-recorder: Stop")), "the recorder did not end on the stop state: {out:?}");
    }
    let trace = run.trace();

    // states per arena: ticks 0..T-1 and the episode end, every round; then the stop
    let states = (ROUNDS * (HORIZON + 1)) as usize;
    for (file, traced_per_arena) in [(&full, [ROUNDS, ROUNDS]), (&sparse, [ROUNDS, 1])] {
        let name = file.display().to_string();
        let verified = std::process::Command::new(&cli).args(["rrd", "verify", &name]).output().unwrap();
        assert!(verified.status.success(), "rerun rrd verify {name}: {}", String::from_utf8_lossy(&verified.stderr));
        let st = stats_of(file);
        assert_eq!(st["stopped"], true, "{st}");
        let (lost, skipped) = (count(&st, "states_lost"), count(&st, "frames_skipped"));
        assert_eq!(count(&st, "metrics"), states + 1, "{name}: a metrics sample per state: {st}");
        assert_eq!(count(&st, "metrics_lost"), 0, "{name}: {st}");
        assert_eq!(count(&st, "states") + lost, states + 1, "{name}: every state received or counted as lost: {st}");
        assert_eq!(count(&st, "states_dropped"), 0, "{name}: {st}");
        if lost > 0 {
            eprintln!("\n!!!!! {name}: the recorder lost {lost} of {states} states (machine overloaded?); checking what arrived !!!!!\n");
        }

        let summary = row_counts(&rerun(&cli, &["rrd", "print", &name]));
        let all = rows_by_entity(&rerun(&cli, &["rrd", "print", "-vvv", &name]));
        let stats = rerun(&cli, &["rrd", "stats", &name]);
        for timeline in ["tick:", "step:", "episode:", "wall_time:"] {
            assert!(stats.lines().any(|l| l.trim().starts_with(timeline)), "{name}: no timeline {timeline} in rrd stats:\n{stats}");
        }

        // static scene
        let layout = viz::Layout::new(&small_scenario().herding, ARENAS);
        for a in 0..ARENAS {
            for e in ["cell", "walls", "anchor", "success_radius", "start/leaders", "start/followers"] {
                assert_eq!(summary.get(&format!("/arena/{a}/{e}")), Some(&1), "{name}: static /arena/{a}/{e}");
            }
            // each arena in its own cell of the grid, flipped so that y runs up
            let placed = static_row(&all, &format!("/arena/{a}"));
            let (t, scale) = (numbers(&placed["Transform3D:translation"]), numbers(&placed["Transform3D:scale"]));
            let want = layout.translation(a);
            assert!(
                t.len() == 3 && close(t[0], want[0]) && close(t[1], want[1]) && t[2] == 0.0,
                "{name}: arena {a} at {t:?}, not {want:?}"
            );
            assert_eq!(scale, [1.0, -1.0, 1.0], "{name}: arena {a}");
        }
        assert!(layout.translation(1)[0] - layout.translation(0)[0] >= 3.0 + 2.0 * 1.5, "{name}: the arenas are a delta-disk apart");

        // discs: one per robot per drawn frame, at the true radius, where the world had them
        let mut frames = 0;
        let mut end_frames = 0;
        let mut checked = 0;
        for (a, &traced) in traced_per_arena.iter().enumerate() {
            let (lr, fr, gr) = (
                rows(&all, &format!("/arena/{a}/leaders")),
                rows(&all, &format!("/arena/{a}/followers")),
                rows(&all, &format!("/arena/{a}/graph")),
            );
            assert_eq!(lr.len(), fr.len(), "{name}: arena {a}");
            assert_eq!(lr.len(), gr.len(), "{name}: arena {a}");
            // one static row (the discs' radius and colour) and one row per drawn frame
            assert_eq!(summary.get(&format!("/arena/{a}/leaders")).copied().unwrap_or(0), lr.len() + 1);
            for who in ["leaders", "followers"] {
                assert_eq!(numbers(&static_row(&all, &format!("/arena/{a}/{who}"))["Points2D:radii"]), vec![0.055], "{name}: disc radius");
            }
            frames += lr.len();
            let mut per_tick: HashMap<(u64, u64), (Vec<f64>, Vec<f64>)> = HashMap::new();
            let mut steps = std::collections::HashSet::new();
            for (l, f) in lr.iter().zip(&fr) {
                let (lp, fp) = (numbers(&l["Points2D:positions"]), numbers(&f["Points2D:positions"]));
                assert_eq!(lp.len(), 2 * LEADERS, "{name}: leader discs in {l:?}");
                assert_eq!(fp.len(), 2 * FOLLOWERS, "{name}: follower discs in {f:?}");
                let (tick, episode) = (int(l, "tick"), int(l, "episode"));
                assert_eq!((tick, episode), (int(f, "tick"), int(f, "episode")));
                assert_eq!(episode % ARENAS as u64, a as u64);
                let round = episode / ARENAS as u64;
                assert!(round < ROUNDS);
                assert!(traced == ROUNDS || round == ROUNDS - 1, "{name}: episode {episode} should not be traced");
                per_tick.insert((tick, episode), (lp.clone(), fp.clone()));
                // the world's own trace has the state of every tick before the episode end
                let t = tick - round * HORIZON;
                // on the step timeline every state has its own place: an episode's end (t = T)
                // is not hidden behind the next episode's start, which has the same tick
                let step = int(l, "step");
                assert_eq!(step, round * (HORIZON + 1) + t, "{name}: step of tick {tick}, episode {episode}");
                assert_eq!(int(f, "step"), step);
                assert!(steps.insert(step), "{name}: two frames of arena {a} at step {step}");
                if let Some(line) = trace.get(&(episode, t)) {
                    let (wl, wf) = (line["leaders"].as_array().unwrap(), line["followers"].as_array().unwrap());
                    for (i, p) in wl.iter().chain(wf).enumerate() {
                        let got = if i < LEADERS { &lp[2 * i..2 * i + 2] } else { &fp[2 * (i - LEADERS)..2 * (i - LEADERS) + 2] };
                        assert!(
                            close(got[0], p[0].as_f64().unwrap()) && close(got[1], p[1].as_f64().unwrap()),
                            "{name}: robot {i} at {tick}"
                        );
                    }
                    checked += 1;
                } else {
                    assert_eq!(t, HORIZON, "{name}: a frame at tick {tick} of episode {episode} that the world never had");
                    end_frames += 1;
                }
            }
            // every leader's delta-disk in every drawn frame: a strip per leader
            let dr = rows(&all, &format!("/arena/{a}/delta"));
            assert_eq!(dr.len(), lr.len(), "{name}: arena {a}: a delta-disk row per frame");
            for d in &dr {
                let leaders = per_tick[&(int(d, "tick"), int(d, "episode"))].0.len() / 2;
                assert_eq!(d.get("LineStrips2D:radii").map(|c| numbers(c).len()), Some(leaders), "{name}: delta-disks");
            }
            // the delta-disk graph: one strip per follower-leader pair within delta
            for g in &gr {
                let (tick, episode) = (int(g, "tick"), int(g, "episode"));
                assert!(!g.contains_key("LineStrips2D:colors"), "{name}: the graph's colour is static");
                let (lp, fp) = &per_tick[&(tick, episode)];
                let mut want = 0;
                for f in fp.chunks(2) {
                    for l in lp.chunks(2) {
                        want += usize::from((f[0] - l[0]).powi(2) + (f[1] - l[1]).powi(2) <= 1.5f64.powi(2));
                    }
                }
                let got = g.get("LineStrips2D:radii").map(|c| numbers(c).len()).unwrap_or(0);
                assert_eq!(got, want, "{name}: graph edges at tick {tick} of episode {episode}");
            }
        }
        // points have no heading: no arrows of bodies
        for a in 0..ARENAS {
            assert!(rows(&all, &format!("/arena/{a}/bodies")).is_empty(), "{name}: body arrows of points");
        }
        // every frame of a traced episode was drawn or counted as skipped (or its state lost)
        let want_frames = (traced_per_arena.iter().sum::<u64>() * (HORIZON + 1)) as usize;
        assert!(
            frames + skipped <= want_frames && frames + skipped + lost * ARENAS >= want_frames,
            "{name}: {frames} frames drawn + {skipped} skipped"
        );
        if lost == 0 {
            assert_eq!(frames + skipped, want_frames, "{name}: {frames} frames drawn + {skipped} skipped");
        }
        assert_eq!(frames, count(&st, "frames"));
        assert!(checked > 0);

        // headings: 8 arrows per leader and drawn tick, the chosen one thick, matching the world's trace
        let mut sets = 0;
        for a in 0..ARENAS {
            for i in 0..LEADERS {
                for r in rows(&all, &format!("/arena/{a}/headings/{i}")) {
                    let radii = numbers(&r["Arrows2D:radii"]);
                    assert_eq!(radii.len(), 8, "{name}: arrows of leader {i}: {r:?}");
                    let thick: Vec<usize> = (0..8).filter(|&k| radii[k] > 0.008).collect();
                    assert_eq!(thick.len(), 1, "{name}: one chosen heading per set: {radii:?}");
                    let (tick, episode) = (int(&r, "tick"), int(&r, "episode"));
                    let line = &trace[&(episode, tick - episode / ARENAS as u64 * HORIZON)];
                    assert_eq!(line["actions"][i].as_i64().unwrap(), thick[0] as i64, "{name}: heading of leader {i} at tick {tick}");
                    sets += 1;
                }
            }
        }
        assert_eq!(sets, count(&st, "heading_sets"));
        // every drawn frame that expects commands (not an episode end) has every leader's set,
        // or the recorder counted it missing (the command buffer overflowed)
        let missing = count(&st, "heading_sets_missing");
        assert_eq!(sets + missing, (frames - end_frames) * LEADERS, "{name}: heading sets of {frames} frames, {end_frames} episode ends");
        if missing > 0 {
            eprintln!("\n!!!!! {name}: {missing} heading sets missing: leader commands lost (machine overloaded?) !!!!!\n");
        }
        assert!(sets > 0, "{name}: no heading arrows");

        // metrics: every state of every traced episode, J matching the world's trace
        for (a, &traced) in traced_per_arena.iter().enumerate() {
            let j = rows(&all, &format!("/metrics/J/{a}"));
            let chi = rows(&all, &format!("/metrics/chi/{a}"));
            let reward = rows(&all, &format!("/metrics/reward/{a}"));
            // every state of a traced episode (untraced ones have their outcome only)
            let traced = traced as usize;
            assert_eq!(j.len(), traced * (HORIZON as usize + 1), "{name}: J of arena {a}");
            assert_eq!(chi.len(), j.len(), "{name}: chi of arena {a}");
            // no reward at the first state of each episode
            assert_eq!(reward.len(), traced * HORIZON as usize, "{name}: reward of arena {a}");
            for r in &j {
                let (tick, episode) = (int(r, "tick"), int(r, "episode"));
                let t = tick - episode / ARENAS as u64 * HORIZON;
                assert_eq!(int(r, "step"), episode / ARENAS as u64 * (HORIZON + 1) + t, "{name}: step of J at tick {tick}");
                if let Some(line) = trace.get(&(episode, t)) {
                    let f = line["followers"].as_array().unwrap();
                    let want =
                        f.iter().map(|p| p[0].as_f64().unwrap().powi(2) + p[1].as_f64().unwrap().powi(2)).sum::<f64>() / f.len() as f64;
                    assert!(close(numbers(&r["Scalars:scalars"])[0], want), "{name}: J at tick {tick}");
                }
            }
            // the reward is J(t-1) - J(t)
            let j_at: HashMap<(u64, u64), f64> =
                j.iter().map(|r| ((int(r, "episode"), int(r, "tick")), numbers(&r["Scalars:scalars"])[0])).collect();
            for r in &reward {
                let (tick, episode) = (int(r, "tick"), int(r, "episode"));
                let want = j_at[&(episode, tick - 1)] - j_at[&(episode, tick)];
                assert!(close(numbers(&r["Scalars:scalars"])[0], want), "{name}: reward at tick {tick}");
            }
        }
        // the runtime's figures: the latency of every tick, the misses counted
        assert_eq!(rows(&all, "/runtime/tick_latency_us").len(), (ROUNDS * HORIZON) as usize, "{name}");
        let misses = rows(&all, "/runtime/deadline_misses");
        assert!(misses.iter().all(|r| numbers(&r["Scalars:scalars"])[0] == 0.0), "{name}: deadline misses");
        // an episode's outcome per episode
        assert_eq!(rows(&all, "/episodes/success").len(), ARENAS * ROUNDS as usize, "{name}");
        assert_eq!(rows(&all, "/runtime/round_max_latency_us").len(), ROUNDS as usize, "{name}");
        // the event log: a start and an end line per arena-episode, the stop, the summary
        assert_eq!(summary.get("/log").copied().unwrap_or(0), 2 * ARENAS * ROUNDS as usize + 2, "{name}");
        assert!(summary.contains_key("/recorder/frames_skipped") && summary.contains_key("/recorder/states_lost"));
        eprintln!("{name}: {frames} frames ({skipped} skipped), {sets} heading sets, {checked} frames checked against the trace");
    }
    std::thread::sleep(Duration::from_millis(50));
    run.clean_up();
}

/// GRITSbots have headings: each robot's arrow in `arena/0/bodies` points the way the world's
/// trace says it faces, tick by tick; points and discs draw none (the run above).
#[test]
fn a_unicycle_run_draws_each_robot_the_way_the_world_has_it_facing() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    let dir = temp_dir("record-unicycle");
    let text = "name = \"viz-unicycle\"\nseed = 5\n[herding]\nfollowers = 2\nhorizon = 6\n\
                [run]\npolicy = \"drive\"\nepisodes = 1\nkinematics = \"unicycle\"\n";
    let run = Run::new(&dir, Scenario::from_toml(text, "test").unwrap());
    run.run_all(&[("recorder", vec![])]);
    let trace = run.trace();
    let name = dir.join("recording.rrd").display().to_string();
    let all = rows_by_entity(&rerun(&cli, &["rrd", "print", "-vvv", &name]));
    let bodies = rows(&all, "/arena/0/bodies");
    assert!(!bodies.is_empty(), "no heading arrows in {name}");
    let mut checked = 0;
    for r in &bodies {
        let (origins, vectors) = (numbers(&r["Arrows2D:origins"]), numbers(&r["Arrows2D:vectors"]));
        assert_eq!((origins.len(), vectors.len()), (6, 6), "an arrow per robot: {r:?}");
        let Some(line) = trace.get(&(int(r, "episode"), int(r, "tick"))) else { continue };
        let (faces, at) =
            (line["headings"].as_array().unwrap(), line["leaders"].as_array().unwrap().iter().chain(line["followers"].as_array().unwrap()));
        for (k, (theta, p)) in faces.iter().zip(at).enumerate() {
            let theta = theta.as_f64().unwrap();
            let (vx, vy) = (vectors[2 * k], vectors[2 * k + 1]);
            assert!(close((vx * vx + vy * vy).sqrt(), 1.5 * 0.055), "robot {k}: length of {vx}, {vy}");
            let off = (vy.atan2(vx) - theta + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            assert!(off.abs() < 1e-5, "robot {k} at tick {}: arrow {}, trace {theta}", int(r, "tick"), vy.atan2(vx));
            assert!(close(origins[2 * k], p[0].as_f64().unwrap()) && close(origins[2 * k + 1], p[1].as_f64().unwrap()), "robot {k}");
        }
        checked += 1;
    }
    assert!(checked >= 5, "{checked} frames checked against the trace");
    run.clean_up();
}

#[test]
fn a_run_with_an_anchor_per_episode_draws_each_episodes_anchor() {
    let Some(cli) = rerun_cli_or_skip() else {
        return;
    };
    let dir = temp_dir("record-anchors");
    let text = "name = \"viz-anchors\"\nseed = 9\n[herding]\nfollowers = 2\nhorizon = 4\n\
                anchor_region = { min = [0.0, 0.0], max = [3.0, 2.0] }\nleader_start_rule = \"behind\"\n\
                [run]\npolicy = \"drive\"\narenas = 2\nepisodes = 3\n";
    let run = Run::new(&dir, Scenario::from_toml(text, "test").unwrap());
    run.run_all(&[("recorder", vec![])]);
    let trace = run.trace();
    let name = dir.join("recording.rrd").display().to_string();
    let all = rows_by_entity(&rerun(&cli, &["rrd", "print", "-vvv", &name]));
    let mut seen = std::collections::BTreeSet::new();
    for a in 0..2 {
        // no static anchor: one row per episode, at its first tick, where the trace says
        let anchors = rows(&all, &format!("/arena/{a}/anchor"));
        assert_eq!(anchors.len(), 3, "arena {a}: {anchors:?}");
        assert_eq!(all[&format!("/arena/{a}/anchor")].len(), 3, "arena {a}: a static anchor besides");
        for r in &anchors {
            let (episode, tick) = (int(r, "episode"), int(r, "tick"));
            let line = &trace[&(episode, 0)];
            assert_eq!(tick, line["tick"].as_u64().unwrap() + episode / 2 * 4, "episode {episode} drawn at its start");
            let (got, want) =
                (numbers(&r["Points2D:positions"]), [line["anchor"][0].as_f64().unwrap(), line["anchor"][1].as_f64().unwrap()]);
            assert!(got.len() == 2 && close(got[0], want[0]) && close(got[1], want[1]), "episode {episode}: {got:?} vs {want:?}");
            seen.insert(format!("{got:?}"));
            // the circle and the leader's start move with it
            assert_eq!(rows(&all, &format!("/arena/{a}/success_radius")).len(), 3);
            assert_eq!(rows(&all, &format!("/arena/{a}/start/leaders")).len(), 3);
        }
    }
    assert_eq!(seen.len(), 6, "six episodes, six anchors: {seen:?}");
    run.clean_up();
}

/// The recorder's cost: the world's tick latency p50 without a recorder and with one at each
/// CPU priority, runs interleaved in one session.
/// `cargo test --release -p viz --test record -- --ignored --nocapture recorder_overhead`
#[test]
#[ignore]
fn recorder_overhead() {
    let mut s = Scenario::load(None).unwrap();
    s.run.policy = "greedy".parse().unwrap();
    s.run.episodes = std::env::var("VIZ_OVERHEAD_EPISODES").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let modes: Vec<String> =
        std::env::var("VIZ_OVERHEAD_MODES").unwrap_or("off,idle,low,normal".into()).split(',').map(String::from).collect();
    let modes: Vec<&str> = modes.iter().map(String::as_str).collect();
    let repeats = std::env::var("VIZ_OVERHEAD_REPEATS").ok().and_then(|v| v.parse().ok()).unwrap_or(2);
    let mut results: HashMap<&str, Vec<(f64, f64, f64)>> = HashMap::new();
    for rep in 0..repeats {
        for &mode in &modes {
            let dir = temp_dir(&format!("overhead-{mode}-{rep}"));
            let run = Run::new(&dir, s.clone());
            let recs: Vec<(&str, Vec<String>)> =
                if mode == "off" { vec![] } else { vec![("recorder", vec!["--priority".into(), mode.into()])] };
            run.run_all(&recs);
            let ws = run.world_stats();
            let (p50, p99) = (ws["tick_latency_us"]["p50"].as_f64().unwrap(), ws["tick_latency_us"]["p99"].as_f64().unwrap());
            let total = ws["tick_total_us"]["p50"].as_f64().unwrap();
            let skipped = if mode == "off" { String::new() } else { format!(", recorder {}", stats_of(&dir.join("recording.rrd"))) };
            eprintln!(
                "recorder {mode:6}: tick latency p50 {p50:7.1} us, p99 {p99:7.1} us, whole tick p50 {total:7.1} us ({} ticks){skipped}",
                ws["ticks"]
            );
            results.entry(mode).or_default().push((p50, p99, total));
            run.clean_up();
        }
    }
    for &mode in &modes {
        let v = &results[mode];
        let mean = |k: fn(&(f64, f64, f64)) -> f64| v.iter().map(k).sum::<f64>() / v.len() as f64;
        eprintln!(
            "recorder {mode:6}: mean of {} runs: tick latency p50 {:.1} us, p99 {:.1} us, whole tick p50 {:.1} us",
            v.len(),
            mean(|r| r.0),
            mean(|r| r.1),
            mean(|r| r.2)
        );
    }
}
