#!/usr/bin/env python3
"""The anchor elsewhere than (0, 0): held-out success of trained networks and of the baselines,
each evaluated on every scenario of scenarios/anchors/ (the anchor at the four corners, the
middles of the four walls, the centre; the leader starting opposite it), 1000 episodes, T = 100
and 300.

Usage: scripts/anchor-table.py [--swarm PATH] [--episodes 1000] [--baselines drive,greedy]
                               [--out bench-results/anchors.csv] Q-FILE ...
Prints one markdown row per scenario: each network's success@100 / success@300, the worst of the
networks, and the baselines'.
"""
import argparse, csv, glob, json, os, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--episodes", type=int, default=1000)
ap.add_argument("--baselines", default="drive,greedy")
ap.add_argument("--out", default="bench-results/anchors.csv")
ap.add_argument("qfiles", nargs="+")
a = ap.parse_args()

def ev(scenario, policy, T):
    r = subprocess.run([a.swarm, "eval", scenario, "--policy", policy, "--engine", "ideal", "--episodes", str(a.episodes), "--horizon", str(T), "--json"], check=True, capture_output=True, text=True)
    return json.loads(r.stdout)

scenarios = sorted(glob.glob("scenarios/anchors/*.toml"))
policies = a.qfiles + [b for b in a.baselines.split(",") if b]
rows = []
for sc in scenarios:
    for pol in policies:
        for T in (100, 300):
            r = ev(sc, pol, T)
            r.update(scenario=os.path.basename(sc)[:-5], policy=pol)
            rows.append(r)
            print(f"{sc} {pol} T={T}: {r['success']:.3f}", file=sys.stderr)
os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
keys = ["scenario", "policy", "horizon", "episodes", "success", "success_low", "success_high", "chi", "j_ratio", "median_first_success"]
with open(a.out, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys); w.writeheader()
    for r in rows: w.writerow({k: r.get(k) for k in keys})

def cell(sc, pol):
    g = {r["horizon"]: r for r in rows if r["scenario"] == sc and r["policy"] == pol}
    return f"{g[100]['success']:.3f} / {g[300]['success']:.3f}"

names = [os.path.basename(q) for q in a.qfiles]
print("| anchor (scenario) | " + " | ".join(names) + " | worst network | " + " | ".join(p for p in policies[len(a.qfiles):]) + " |")
print("|---" * (len(policies) + 2) + "|")
for sc in [os.path.basename(s)[:-5] for s in scenarios]:
    worst = min(a.qfiles, key=lambda q: tuple(r["success"] for r in rows if r["scenario"] == sc and r["policy"] == q))
    print(f"| {sc} | " + " | ".join(cell(sc, q) for q in a.qfiles) + f" | {cell(sc, worst)} | " + " | ".join(cell(sc, b) for b in policies[len(a.qfiles):]) + " |")
print(f"\nraw numbers: {a.out}", file=sys.stderr)
