//! The GRITSbot of this crate against the Robotarium's own simulator, the `rps` Python package
//! (`pip install robotarium-python-simulator`): the unicycle step and `set_velocities`'
//! thresholds, the si-to-unicycle map and the controlled point, on random poses and commands;
//! the barrier certificate's answers on herding-like states.
//! Without a Python that imports `rps` the tests say SKIPPED, unless `SWARM_REQUIRE_RPS` is set
//! (CI sets it): then they fail.

use agents::model::Rng;
use robotarium::barrier::{Barrier, Boundary, Precision};
use robotarium::gritsbot::{clip_velocities, si_point, si_to_uni, unicycle_step, Pose, PROJECTION_DISTANCE};
use std::io::Write;
use std::process::{Command, Stdio};

/// The Python that imports `rps` (`SWARM_PYTHON`, else `python3`), or `None` and a SKIPPED line.
fn python(test: &str) -> Option<String> {
    let py = std::env::var("SWARM_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&py).args(["-c", "import rps.robotarium"]).output().is_ok_and(|o| o.status.success());
    assert!(
        ok || std::env::var_os("SWARM_REQUIRE_RPS").is_none(),
        "SWARM_REQUIRE_RPS is set but `{py}` cannot import rps (pip install robotarium-python-simulator)"
    );
    if !ok {
        eprintln!("SKIPPED {test}: `{py}` cannot import rps (pip install robotarium-python-simulator)");
    }
    ok.then_some(py)
}

/// Runs `script` with `input` on stdin; its stdout as JSON.
fn run(py: &str, script: &str, input: &serde_json::Value) -> serde_json::Value {
    let mut child = Command::new(py)
        .args(["-c", script])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("python runs");
    child.stdin.take().expect("stdin").write_all(input.to_string().as_bytes()).expect("write stdin");
    let out = child.wait_with_output().expect("python finishes");
    assert!(out.status.success(), "python failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("python printed JSON")
}

fn random_poses(rng: &mut Rng, n: usize) -> Vec<Pose> {
    (0..n).map(|_| [rng.range(-1.4, 1.4), rng.range(-0.9, 0.9), rng.range(-3.1, 3.1)]).collect()
}

/// 8 robots, 200 iterations of random (v, omega), some beyond the limits: the Robotarium's
/// poses and ours agree to 1e-12 m after every iteration (the goal is 1e-6).
#[test]
fn the_unicycle_step_is_the_robotariums() {
    let Some(py) = python("the_unicycle_step_is_the_robotariums") else { return };
    let mut rng = Rng::new(11);
    let (n, steps) = (8, 200);
    let start = random_poses(&mut rng, n);
    let cmds: Vec<Vec<[f64; 2]>> = (0..steps).map(|_| (0..n).map(|_| [rng.range(-0.3, 0.3), rng.range(-5.0, 5.0)]).collect()).collect();
    let script = r#"
import json, sys
import numpy as np
import rps.robotarium as robotarium
d = json.load(sys.stdin)
x0 = np.array(d["start"]).T.copy()
n = x0.shape[1]
r = robotarium.Robotarium(number_of_robots=n, show_figure=False, sim_in_real_time=False, initial_conditions=x0)
out = []
for c in d["cmds"]:
    r.get_poses()
    r.set_velocities(np.arange(n), np.array(c).T.copy())
    r.step()
    out.append(r.poses.T.tolist())
print(json.dumps(out))
"#;
    let got = run(&py, script, &serde_json::json!({ "start": start, "cmds": cmds }));
    let theirs: Vec<Vec<Pose>> = serde_json::from_value(got).expect("poses");
    let mut ours = start.clone();
    let mut worst: f64 = 0.0;
    for (c, t) in cmds.iter().zip(&theirs) {
        for (q, &[v, w]) in ours.iter_mut().zip(c) {
            let (v, w) = clip_velocities(v, w);
            *q = unicycle_step(*q, v, w);
        }
        for (a, b) in ours.iter().zip(t) {
            let dth = (a[2] - b[2]).sin().abs();
            worst = worst.max((a[0] - b[0]).hypot(a[1] - b[1])).max(dth);
        }
    }
    assert!(worst < 1e-12, "largest difference {worst}");
}

/// The si-to-unicycle map and the controlled point against `create_si_to_uni_mapping`.
#[test]
fn the_map_is_the_robotariums() {
    let Some(py) = python("the_map_is_the_robotariums") else { return };
    let mut rng = Rng::new(12);
    let n = 50;
    let poses = random_poses(&mut rng, n);
    let dxi: Vec<[f64; 2]> = (0..n).map(|_| [rng.range(-0.3, 0.3), rng.range(-0.3, 0.3)]).collect();
    let script = r#"
import json, sys
import numpy as np
from rps.utilities.transformations import create_si_to_uni_mapping
d = json.load(sys.stdin)
si_to_uni, uni_to_si = create_si_to_uni_mapping(projection_distance=0.05)
x = np.array(d["poses"]).T.copy()
u = si_to_uni(np.array(d["dxi"]).T.copy(), x)
print(json.dumps({"dxu": u.T.tolist(), "si": uni_to_si(x).T.tolist()}))
"#;
    let got = run(&py, script, &serde_json::json!({ "poses": poses, "dxi": dxi }));
    let dxu: Vec<[f64; 2]> = serde_json::from_value(got["dxu"].clone()).expect("dxu");
    let si: Vec<[f64; 2]> = serde_json::from_value(got["si"].clone()).expect("si");
    let mut capped = 0;
    for i in 0..n {
        let (v, w) = si_to_uni(dxi[i], poses[i], PROJECTION_DISTANCE);
        capped += (w.abs() == std::f64::consts::PI) as usize;
        assert!((v - dxu[i][0]).abs() < 1e-12 && (w - dxu[i][1]).abs() < 1e-12, "robot {i}: ({v}, {w}) vs {:?}", dxu[i]);
        let p = si_point(poses[i], PROJECTION_DISTANCE);
        assert!((p[0] - si[i][0]).abs() < 1e-12 && (p[1] - si[i][1]).abs() < 1e-12);
    }
    assert!(capped > 5, "the omega cap was exercised only {capped} times");
}

/// A state for the certificate: the wanted velocities and the points.
type CertificateInput = (Vec<[f64; 2]>, Vec<[f64; 2]>);

/// Herding-like states of 1 leader and 5 followers in the Robotarium's frame (walls at x = +-1.5,
/// y = +-1): half with the followers packed into the corner, still, 0.17-0.2 m apart and near the
/// walls while the leader drives; half with everyone at random, followers fleeing at random
/// velocities. Each is (wanted velocities, points).
fn herding_states(rng: &mut Rng, n: usize) -> Vec<CertificateInput> {
    let packed = [[0.1, 0.1], [0.29, 0.1], [0.1, 0.29], [0.48, 0.1], [0.1, 0.48]];
    (0..n)
        .map(|k| {
            let lead = [rng.range(-1.2, 1.2), rng.range(-0.7, 0.7)];
            let a = rng.range(0.0, std::f64::consts::TAU);
            let mut want = vec![[0.1 * a.cos(), 0.1 * a.sin()]];
            let mut x = vec![lead];
            for p in packed {
                if k % 2 == 0 {
                    x.push([-1.5 + p[0] + rng.range(-0.005, 0.01), -1.0 + p[1] + rng.range(-0.005, 0.01)]);
                    want.push([0.0, 0.0]);
                } else {
                    x.push([rng.range(-1.4, 1.4), rng.range(-0.9, 0.9)]);
                    want.push([rng.range(-0.05, 0.05), rng.range(-0.05, 0.05)]);
                }
            }
            (want, x)
        })
        .collect()
}

/// `rps` solves its certificate loosely (cvxopt stopped at a relative gap of 1e-2), and its
/// answer differs from the QP's optimum: it pushes robots away from the walls and from each
/// other. The certificate solved as rps solves it ([`Precision::Rps`]) is nearer rps's answers
/// than the exact optimum is, and deviates from the optimum the way rps does.
#[test]
fn the_certificate_solved_as_rps_solves_it_answers_as_rps_does() {
    let Some(py) = python("the_certificate_solved_as_rps_solves_it_answers_as_rps_does") else { return };
    let mut rng = Rng::new(13);
    let states = herding_states(&mut rng, 200);
    let script = r#"
import json, sys
import numpy as np
from rps.utilities import barrier_certificates as b
make = getattr(b, "create_single_integrator_barrier_certificate_with_boundary", None) or b.create_si_barrier_certificate_with_boundary
f = make(barrier_gain=100, safety_radius=0.17, magnitude_limit=0.2, boundary_points=np.array([-1.5, 1.5, -1.0, 1.0]))
out = [np.asarray(f(np.array(w).T.copy(), np.array(x).T.copy())).T.tolist() for w, x in json.load(sys.stdin)]
print(json.dumps(out))
"#;
    let got = run(&py, script, &serde_json::json!(states));
    let theirs: Vec<Vec<[f64; 2]>> = serde_json::from_value(got).expect("velocities");
    let boundary = Boundary { x_min: -1.5, x_max: 1.5, y_min: -1.0, y_max: 1.0 };
    let loose = Barrier::robotarium(boundary);
    let exact = Barrier { precision: Precision::Exact, ..loose };
    let (mut off_exact, mut off_loose, mut dot, mut nr, mut nl, mut still_push) = (0.0, 0.0, 0.0, 0.0, 0.0, 0);
    for ((want, x), rps) in states.iter().zip(&theirs) {
        let e = exact.filter(want, x).expect("exact").velocities;
        let l = loose.filter(want, x).expect("loose").velocities;
        for i in 0..x.len() {
            let dr = [rps[i][0] - e[i][0], rps[i][1] - e[i][1]];
            let dl = [l[i][0] - e[i][0], l[i][1] - e[i][1]];
            off_exact += dr[0].hypot(dr[1]);
            off_loose += (rps[i][0] - l[i][0]).hypot(rps[i][1] - l[i][1]);
            dot += dr[0] * dl[0] + dr[1] * dl[1];
            nr += dr[0] * dr[0] + dr[1] * dr[1];
            nl += dl[0] * dl[0] + dl[1] * dl[1];
            // a still follower in the packed corner is pushed out of it, in both
            if want[i] == [0.0, 0.0] && rps[i][0] + rps[i][1] > 0.0 && l[i][0] + l[i][1] > 0.0 {
                still_push += 1;
            }
        }
    }
    let cos = dot / (nr * nl).sqrt();
    eprintln!(
        "mean |rps - exact| {:.3e}, |rps - ours| {:.3e}, cos of the deviations {cos:.3}, {still_push} of 500 still followers pushed out",
        off_exact / 1200.0,
        off_loose / 1200.0
    );
    assert!(off_loose < 0.6 * off_exact, "ours {off_loose} is not nearer rps than the optimum {off_exact}");
    assert!(cos > 0.8, "the deviations from the optimum point different ways: cos {cos}");
    assert!(still_push > 400, "only {still_push} of 500 still followers pushed out of the corner by both");
}
