"""Development harness for main.py (not part of the export).

Builds an EXPORT as `swarm export robotarium` would (the network of models/default-seed0.json,
the default herding and robot numbers, a staging grid, a default start), writes an exported copy
of main.py (the `EXPORT = None  # __SWARM_EXPORT__` line replaced by `EXPORT = json.loads(...)`)
into --out, and runs it:

    python dev_export.py [--out DIR] [--horizon T] [--episodes K] [--forward-check] [--team [MODEL]]

--forward-check compares main.q_values (float64) with an independent float32 forward pass
that follows the Rust loops of agents/src/nets/setnet.rs and head.rs operation by operation.

--team builds the export of a team network instead (default models/bodies-leaders-2-seed0.json):
2 leaders, 10 followers, herd radius 0.5 sqrt(10 / 5) (the density rule), horizon 300, the
staging of robotarium/src/world.rs (rows of eight) and a start drawn from the start regions;
its --forward-check follows teamnet.rs, team_views.rs and view.rs (each leader's own view).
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
    herding = {"width": 3.0, "height": 2.0, "dt": 1.0, "anchor": [0.0, 0.0], "delta": 1.5, "leader_speed": 0.1,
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


TEAM_MODEL = os.path.join(ROOT, "models", "bodies-leaders-2-seed0.json")


def staging(n, h):
    """robotarium::world::staging: rows of eight across the middle, 0.35 m apart in y, facing +x."""
    cols = min(max(n, 1), 8)
    rows = -(-n // cols)
    x = lambda c: 0.5 * h["width"] if cols == 1 else 0.3 + c * (h["width"] - 0.6) / (cols - 1)
    return [[x(i % cols), 0.5 * h["height"] + 0.35 * (i // cols - 0.5 * (rows - 1)), 0.0] for i in range(n)]


def build_team_export(model, rng, leaders=2, followers=10):
    """The export of a team network: the default world with L leaders and F followers, the
    density rule's herd radius, horizon 300, the Rust staging and a start drawn from the regions."""
    ex = build_export(model)
    assert ex["network"]["kind"] == "team", f"{model} is not a team network"
    h = dict(ex["herding"], leaders=leaders, followers=followers, horizon=300,
             herd_radius=0.5 * (followers / 5.0) ** 0.5)
    ex = dict(ex, herding=h, staging=staging(leaders + followers, h))
    ex["start"] = draw_start(rng, h)
    return ex


def draw_start(rng, h):
    """A start from HerdingParams' default regions: followers in [1, 2] x [0.5, 1.5], 0.2 m apart;
    leaders in [2.5, 3] x [1.5, 2] kept 0.15 m off the walls, 0.2 m apart."""
    def points(n, lo, hi):
        ps = []
        while len(ps) < n:
            p = rng.uniform(lo, hi)
            if all(np.hypot(*(p - q)) >= 0.2 for q in ps):
                ps.append(p)
        return [p.tolist() for p in ps]
    fs = points(h["followers"], [1.0, 0.5], [2.0, 1.5])  # followers first, as this harness always drew
    return {"leaders": points(h["leaders"], [2.5, 1.5], [2.85, 1.85]), "followers": fs}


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
    return [ex["start"]] + [draw_start(rng, ex["herding"]) for _ in range(k - 1)]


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


def team_view_f32(ex, leaders, followers, leader, f32=np.float32):
    """view.rs then team_views.rs: leader `leader`'s view (world frame, f64), encoded in the
    mirrored frame in f64 and each number cast to f32 (`v as f32`)."""
    h = ex["herding"]
    inside = lambda l, r: (r[0] - l[0]) * (r[0] - l[0]) + (r[1] - l[1]) * (r[1] - l[1]) <= h["delta"] * h["delta"]
    me = leaders[leader]
    seen_f = [f for f in followers if inside(me, f)]
    seen_l = [o for i, o in enumerate(leaders) if i != leader and inside(me, o)]
    fx, fy = h["anchor"][0] > 0.5 * h["width"], h["anchor"][1] > 0.5 * h["height"]
    pt = lambda q: [h["width"] - q[0] if fx else q[0], h["height"] - q[1] if fy else q[1]]
    nrm = lambda v: (v[0] * v[0] + v[1] * v[1]) ** 0.5
    a, l = pt(h["anchor"]), pt(me)
    frows, lrows = [], []
    for f in seen_f:
        f = pt(f)
        d, g = [f[0] - l[0], f[1] - l[1]], [f[0] - a[0], f[1] - a[1]]
        frows.append([f32(v) for v in [d[0], d[1], nrm(d), g[0], g[1], nrm(g), 1.0 if nrm(g) > h["herd_radius"] else 0.0]])
    for o in seen_l:
        o = pt(o)
        d, g = [o[0] - l[0], o[1] - l[1]], [o[0] - a[0], o[1] - a[1]]
        lrows.append([f32(v) for v in [d[0], d[1], nrm(d), g[0], g[1], nrm(g)]])
    la = [l[0] - a[0], l[1] - a[1]]
    glob = [f32(v) for v in [la[0], la[1], nrm(la), l[0], h["width"] - l[0], l[1], h["height"] - l[1], a[0], a[1],
                             0.1 * len(seen_f), 0.5 * len(seen_l)]]
    return frows, lrows, glob, (fx, fy)


def forward_team_f32(ex, leaders, followers, leader, f32=np.float32):
    """TeamNet::view_values in f32, the loops of teamnet.rs forward_one and head.rs forward_one
    (the loops over the units are numpy f32 vectors: each element rounds as the Rust scalar);
    with f32=np.float64 the same loops in f64, whose difference to main.py is rounding only."""
    net = ex["network"]
    e, hd = net["embed"], net["hidden"]
    p = np.array(net["params"], dtype=f32)
    wf = 0
    bf = wf + 7 * e
    wl = bf + e
    bl = wl + 6 * e
    wh = bl + e
    bh = wh + (4 * e + 11) * hd
    wo = bh + hd
    bo = wo + hd * 8
    assert bo + 8 == len(p)
    frows, lrows, glob, (fx, fy) = team_view_f32(ex, leaders, followers, leader, f32)
    pooled = np.zeros(4 * e + 11, dtype=f32)
    for rows, features, w, b, at in ((frows, 7, wf, bf, 0), (lrows, 6, wl, bl, 2 * e)):
        for row in rows:
            z = p[b:b + e].copy()
            for i, x in enumerate(row):
                z = z + x * p[w + i * e:w + (i + 1) * e]  # *zk += x * wk
            act = np.maximum(z, f32(0))
            pooled[at:at + e] = pooled[at:at + e] + act
            pooled[at + e:at + 2 * e] = np.maximum(pooled[at + e:at + 2 * e], act)
        inv = f32(1) / f32(max(len(rows), 1))
        pooled[at:at + e] = pooled[at:at + e] * inv
    pooled[4 * e:] = glob
    hid = p[bh:bh + hd].copy()
    for i, x in enumerate(pooled):
        hid = hid + x * p[wh + i * hd:wh + (i + 1) * hd]
    q = p[bo:bo + 8].copy()
    for i, x in enumerate(hid):
        q = q + max(x, f32(0)) * p[wo + i * 8:wo + (i + 1) * 8]

    def heading(k):
        if fx:
            k = (12 - k) % 8
        if fy:
            k = (8 - k) % 8
        return k
    return np.array([float(q[heading(k)]) for k in range(8)])


def team_states(rng, n):
    """n random team states (anchor, leaders, followers, leader) of four kinds in turn: uniform
    over the arena; a leader in a corner with every follower out of its sight (an empty view);
    the leaders clustered (they see each other); the team export's start regions."""
    out = []
    for t in range(n):
        anchor = [[0.0, 0.0], [3.0, 0.0], [0.0, 2.0], [3.0, 2.0], [0.7, 1.6]][t % 5]
        L, F, kind = 1 + t % 4, t % 13, (t // 5) % 4
        if kind == 0:
            leaders, followers = rng.uniform([0, 0], [3, 2], (L, 2)), rng.uniform([0, 0], [3, 2], (F, 2))
        elif kind == 1:
            leaders = rng.uniform([0, 0], [3, 2], (L, 2))
            leaders[0] = rng.uniform([0, 0], [0.3, 0.3])
            followers = rng.uniform([1.8, 0.8], [3, 2], (F, 2))  # > 1.5 m from [0, 0.3]^2
        elif kind == 2:
            c = rng.uniform([0.5, 0.5], [2.5, 1.5])
            leaders, followers = c + rng.uniform(-0.5, 0.5, (L, 2)), rng.uniform([0, 0], [3, 2], (F, 2))
        else:
            leaders, followers = rng.uniform([2.5, 1.5], [3, 2], (L, 2)), rng.uniform([1, 0.5], [2, 1.5], (F, 2))
        out.append((anchor, leaders, followers, int(rng.integers(L)) if kind != 1 else 0))
    return out


def team_forward_check(ex, rng, n=400):
    sys.path.insert(0, HERE)
    import main
    h = ex["herding"]
    # view.rs's unit test and doc example, exactly
    p3 = dict(h, delta=1.5)
    L3, F3 = np.array([[1.0, 1.0], [2.4, 1.0], [2.6, 1.0]]), np.array([[1.0, 2.0], [2.5, 1.0], [2.6, 1.9], [0.0, 0.0]])
    me, ls, fs = main.leader_view(L3, F3, 0, p3)
    assert [list(v) for v in fs] == [[1.0, 2.0], [2.5, 1.0], [0.0, 0.0]] and [list(v) for v in ls] == [[2.4, 1.0]]
    me, ls, fs = main.leader_view(L3, F3, 2, p3)
    assert [list(v) for v in fs] == [[2.5, 1.0], [2.6, 1.9]] and [list(v) for v in ls] == [[2.4, 1.0]]
    me, ls, fs = main.leader_view(np.array([[2.8, 1.8], [0.2, 0.2]]), np.array([[1.6, 1.0], [2.5, 1.5], [0.1, 1.9]]), 0, p3)
    assert [list(v) for v in fs] == [[1.6, 1.0], [2.5, 1.5]] and not ls
    worst, worst64, flips, empty, with_leaders, close = 0.0, 0.0, 0, 0, 0, 0
    for anchor, leaders, followers, k in team_states(rng, n):
        e = dict(ex, herding=dict(h, anchor=anchor))
        _, ls, fs = main.leader_view(leaders, followers, k, e["herding"])
        empty += not fs
        with_leaders += bool(ls)
        q64 = main.q_values(leaders, followers, k, export=e)
        q32 = forward_team_f32(e, leaders.tolist(), followers.tolist(), k)
        worst = max(worst, float(np.max(np.abs(q64 - q32) / (1 + np.abs(q32)))))
        loops64 = forward_team_f32(e, leaders.tolist(), followers.tolist(), k, np.float64)
        worst64 = max(worst64, float(np.max(np.abs(q64 - loops64) / (1 + np.abs(loops64)))))
        flips += int(main.argmax(q64) != main.argmax(q32))
        top = np.sort(q32)[-2:]
        close += int(top[1] - top[0] < 1e-4 * (1 + abs(top[1])))
    print(f"team forward check: {n} states ({empty} with no follower in view, {with_leaders} seeing another leader), "
          f"worst relative difference f64 vs f32 {worst:.2e} (vs the loops in f64 {worst64:.1e}), argmax differs in {flips} "
          f"({close} states with the top two within 1e-4)")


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
    ap.add_argument("--team", nargs="?", const=TEAM_MODEL, default=None, metavar="MODEL")
    a = ap.parse_args()
    rng = np.random.default_rng(a.seed)
    ex = build_team_export(a.team, rng) if a.team else build_export()
    if a.forward_check:
        (team_forward_check if a.team else forward_check)(ex, rng)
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
