#!/usr/bin/env python3
"""Where a policy herds to: held-out success at a grid of anchors over the arena, as a CSV and a
heat map (PNG).

Every anchor of the grid (COLSxROWS points, at least MARGIN from the walls, the four corners
added) is evaluated with `swarm eval SCENARIO --anchor X,Y --engine ideal` (or --engine ENGINE)
on the same held-out episodes. The leader starts where the model's `leader_start_rule =
"behind"` puts it (behind the flock from the anchor, docs/model.md) and the followers in the
middle, as in the paper. SCENARIO is the embedded default with that rule (for a network of one
anchor) unless --scenario names one (`scenarios/anchors/anywhere.toml` for a goal-conditioned
network).

Usage: scripts/anchor-heatmap.py --policy P [--scenario FILE] [--swarm PATH] [--grid 7x5] [--margin 0.3]
       [--episodes 1000] [--horizon 100] [--engine ideal] [--out bench-results/anchor-heatmap]
Writes OUT.csv (anchor, success, chi) and OUT.png (needs matplotlib).
"""
import argparse, csv, json, os, subprocess, sys, tempfile

from arena_plot import anchor_map

ap = argparse.ArgumentParser()
ap.add_argument("--policy", required=True)
ap.add_argument("--scenario", default=None, help="default: the embedded default with leader_start_rule = behind")
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--grid", default="7x5", help="COLSxROWS anchors inside the margin")
ap.add_argument("--margin", type=float, default=0.3)
ap.add_argument("--episodes", type=int, default=1000)
ap.add_argument("--horizon", type=int, default=100)
ap.add_argument("--engine", default="ideal")
ap.add_argument("--out", default="bench-results/anchor-heatmap")
a = ap.parse_args()
W, H = 3.0, 2.0
cols, rows = (int(v) for v in a.grid.lower().split("x"))
if cols < 2 or rows < 2 or not 0 <= a.margin < min(W, H) / 2:
    sys.exit(f"anchor-heatmap: --grid needs at least 2x2 and --margin below {min(W, H) / 2} m")


xs = [a.margin + (W - 2 * a.margin) * i / (cols - 1) for i in range(cols)]
ys = [a.margin + (H - 2 * a.margin) * j / (rows - 1) for j in range(rows)]
anchors = [(x, y) for y in ys for x in xs] + [(0.0, 0.0), (W, 0.0), (0.0, H), (W, H)]
results = []
with tempfile.TemporaryDirectory() as d:
    sc = a.scenario
    if sc is None:
        sc = os.path.join(d, "behind.toml")
        with open(sc, "w") as f:
            f.write('name = "anchor-heatmap"\n[herding]\nleader_start_rule = "behind"\n')
    for ax, ay in anchors:
        r = subprocess.run([a.swarm, "eval", sc, "--anchor", f"{ax},{ay}", "--policy", a.policy, "--engine", a.engine,
                            "--episodes", str(a.episodes), "--horizon", str(a.horizon), "--json"], capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"anchor-heatmap: swarm eval at ({ax}, {ay}) failed: {r.stderr.strip()}")
        e = json.loads(r.stdout.strip().splitlines()[-1])
        results.append({"x": round(ax, 4), "y": round(ay, 4), "success": e["success"], "chi": e["chi"]})
        print(f"({ax:.2f}, {ay:.2f}): success {e['success']:.3f}", file=sys.stderr)
os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
with open(f"{a.out}.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(results[0]))
    w.writeheader()
    w.writerows(results)
print(f"wrote {a.out}.csv", file=sys.stderr)
grid = [[next(r["success"] for r in results if abs(r["x"] - x) < 1e-9 and abs(r["y"] - y) < 1e-9) for x in xs] for y in ys]
corners = [(r["x"], r["y"], r["success"]) for r in results if r["x"] in (0.0, W) and r["y"] in (0.0, H)]
anchor_map(f"{a.out}.png", f"success@{a.horizon} of {os.path.basename(a.policy)} by anchor ({a.episodes} held-out episodes, {a.engine})",
           f"success@{a.horizon}", W, H, corners, grid=(xs, ys, grid))
