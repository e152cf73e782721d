"""Development harness for main.py (not part of the export).

Builds an EXPORT as `swarm export robotarium` would (the network of models/default-seed0.json,
the default herding and robot numbers, a staging grid, a default start), writes an exported copy
of main.py (the `EXPORT = None  # __SWARM_EXPORT__` line replaced by `EXPORT = json.loads(...)`)
into --out, and runs it:

    python dev_export.py [--out DIR] [--horizon T] [--episodes K] [--forward-check]

--forward-check compares main.q_values (float64) with an independent float32 forward pass
that follows the Rust loops of agents/src/nets/setnet.rs and head.rs operation by operation.
"""
import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
MARKER = "EXPORT = None  # __SWARM_EXPORT__"


def build_export(model=os.path.join(ROOT, "models", "default-seed0.json")):
    with open(model) as f:
        m = json.load(f)
    herding = {"width": 3.0, "height": 2.0, "anchor": [0.0, 0.0], "delta": 1.5, "leader_speed": 0.1,
               "follower_speed_cap": 0.05, "herd_radius": 0.5, "horizon": 300, "leaders": 1, "followers": 5}
    robot = {"dt": 0.033, "iterations_per_step": 30, "projection_distance": 0.05, "barrier_gain": 100.0,
             "safety_radius": 0.17, "magnitude_limit": 0.2, "waypoint_gain": 1.0, "waypoint_speed": 0.15,
             "arrival_error": 0.02, "waypoint_iterations": 1500, "max_wheel_velocity": 12.5,
             "wheel_radius": 0.016, "base_length": 0.105, "angular_velocity_limit": 3.141592653589793}
    n = herding["leaders"] + herding["followers"]
    # a grid: x = 0.3 + 0.4 i, rows at y = 1.0 and 1.4 taken in turn, heading +x
    staging = [[0.3 + 0.4 * i, 1.0 if i % 2 == 0 else 1.4, 0.0] for i in range(n)]
    start = {"leaders": [[2.5, 1.5]], "followers": [[1.2, 0.7], [1.8, 0.6], [1.5, 1.0], [1.1, 1.4], [1.9, 1.3]]}
    net = {"kind": m["network"], "embed": m["embed"], "hidden": m["hidden"], "params": [float(v) for v in m["params"]]}
    return {"network": net, "herding": herding, "robot": robot, "staging": staging, "start": start}


def write_exported(ex, out):
    """main.py with its marker line replaced, as the Rust side does."""
    with open(os.path.join(HERE, "main.py")) as f:
        text = f.read()
    assert text.count(MARKER + "\n") == 1, "main.py must hold the marker line exactly once"
    text = text.replace(MARKER, 'EXPORT = json.loads(r"""' + json.dumps(ex) + '""")')
    os.makedirs(out, exist_ok=True)
    path = os.path.join(out, "main.py")
    with open(path, "w") as f:
        f.write(text)
    return path


def random_starts(k, rng, ex):
    """The default start first, then starts drawn like HerdingParams' defaults (followers in
    [1, 2] x [0.5, 1.5], 0.2 m apart; leader in [2.5, 3] x [1.5, 2] kept 0.15 m off the walls)."""
    starts = [ex["start"]]
    while len(starts) < k:
        fs = []
        while len(fs) < ex["herding"]["followers"]:
            p = rng.uniform([1.0, 0.5], [2.0, 1.5])
            if all(np.hypot(*(p - q)) >= 0.2 for q in fs):
                fs.append(p)
        starts.append({"leaders": [rng.uniform([2.5, 1.5], [2.85, 1.85]).tolist()], "followers": [p.tolist() for p in fs]})
    return starts


# ---------------------------------------------------------------- an f32 forward pass, Rust's order

def forward_f32(ex, leaders, followers, leader):
    f32 = np.float32
    net, h = ex["network"], ex["herding"]
    e, hd = net["embed"], net["hidden"]
    p = np.array(net["params"], dtype=f32)
    we, be = 0, 8 * e
    wh = be + e
    bh = wh + (2 * e + 9) * hd
    wo = bh + hd
    bo = wo + hd * 8
    fx, fy = h["anchor"][0] > 0.5 * h["width"], h["anchor"][1] > 0.5 * h["height"]
    pt = lambda q: [h["width"] - q[0] if fx else q[0], h["height"] - q[1] if fy else q[1]]
    a, l = pt(h["anchor"]), pt(leaders[leader])
    rows = []
    for f in followers:
        f = pt(f)
        d, g = [f[0] - l[0], f[1] - l[1]], [f[0] - a[0], f[1] - a[1]]
        dn, gn = np.hypot(*d), np.hypot(*g)
        rows.append([f32(v) for v in [d[0], d[1], dn, g[0], g[1], gn, 1.0 if dn <= h["delta"] else 0.0, 1.0 if gn > h["herd_radius"] else 0.0]])
    la = [l[0] - a[0], l[1] - a[1]]
    glob = [f32(v) for v in [la[0], la[1], np.hypot(*la), l[0], h["width"] - l[0], l[1], h["height"] - l[1], a[0], a[1]]]
    pooled = [f32(0)] * (2 * e + 9)
    for j, row in enumerate(rows):
        z = list(p[be:be + e])
        for i, x in enumerate(row):
            for k in range(e):
                z[k] = f32(z[k] + f32(x * p[we + i * e + k]))
        for k in range(e):
            act = max(z[k], f32(0))
            pooled[k] = f32(pooled[k] + act)
            if j == 0 or act > pooled[e + k]:
                pooled[e + k] = act
    inv = f32(1) / f32(max(len(rows), 1))
    for k in range(e):
        pooled[k] = f32(pooled[k] * inv)
    pooled[2 * e:] = glob
    hid = list(p[bh:bh + hd])
    for i, x in enumerate(pooled):
        for k in range(hd):
            hid[k] = f32(hid[k] + f32(x * p[wh + i * hd + k]))
    q = list(p[bo:bo + 8])
    for i, x in enumerate(hid):
        x = max(x, f32(0))
        for k in range(8):
            q[k] = f32(q[k] + f32(x * p[wo + i * 8 + k]))

    def heading(k):
        if fx:
            k = (12 - k) % 8
        if fy:
            k = (8 - k) % 8
        return k
    return np.array([float(q[heading(k)]) for k in range(8)])


def forward_check(ex, rng, n=200):
    sys.path.insert(0, HERE)
    import main
    worst, flips = 0.0, 0
    for t in range(n):
        anchor = [[0.0, 0.0], [3.0, 0.0], [0.0, 2.0], [3.0, 2.0], [0.7, 1.6]][t % 5]
        e = dict(ex, herding=dict(ex["herding"], anchor=anchor))
        L = 1 + t % 3
        leaders = rng.uniform([0, 0], [3, 2], size=(L, 2))
        followers = rng.uniform([0, 0], [3, 2], size=(1 + t % 11, 2))
        k = int(rng.integers(L))
        q64 = main.q_values(leaders, followers, k, export=e)
        q32 = forward_f32(e, leaders.tolist(), followers.tolist(), k)
        worst = max(worst, float(np.max(np.abs(q64 - q32) / (1 + np.abs(q32)))))
        flips += int(np.argmax(q64) != np.argmax(q32))
    print(f"forward check: {n} states, worst relative difference f64 vs f32 {worst:.2e}, argmax differs in {flips}")


def main_():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="/tmp/robotarium-dev")
    ap.add_argument("--horizon", type=int, default=None)
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--forward-check", action="store_true")
    a = ap.parse_args()
    ex = build_export()
    rng = np.random.default_rng(a.seed)
    if a.forward_check:
        forward_check(ex, rng)
        return
    script = write_exported(ex, a.out)
    starts = os.path.join(a.out, "starts.json")
    with open(starts, "w") as f:
        json.dump(random_starts(a.episodes, rng, ex), f)
    cmd = [sys.executable, script, "--starts", starts] + (["--horizon", str(a.horizon)] if a.horizon else [])
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.time() - t0
    sys.stdout.write(p.stdout)
    sys.stderr.write(p.stderr[-3000:])
    print(f"exit {p.returncode}, {dt:.1f} s wall for {a.episodes} episode(s): {script}")


if __name__ == "__main__":
    main_()
