#!/usr/bin/env python3
"""Per-seed results of learner variants on the held-out protocol (1000 episodes, T = 100 and 300).

Usage: scripts/learner-table.py [--seeds 0,1,2,3,4] [--jobs 2] [--out bench-results/learner]
                                NAME=TRAIN-TOML ...
Each variant is a name and the body of a [train] table on top of the embedded default (its
arenas per round included, 4), e.g.
  default=  'n1=n_step = 1'  'noshape=shaping_max = 0.0
success_bonus = 0.0'
Trains every (variant, seed) in process with the `train_eval` example of the agents crate
(bit for bit what `swarm train` gives; validation does not change the training, so the
network the learner kept and its last online network come from the same run), writes
OUT/<name>-<seed>.json and prints one markdown row per variant and seed, and the worst seed.
"""
import argparse, concurrent.futures as cf, json, os, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--seeds", default="0,1,2,3,4")
ap.add_argument("--jobs", type=int, default=2)
ap.add_argument("--out", default="bench-results/learner")
ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release/examples/train_eval"))
ap.add_argument("variants", nargs="+")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)
variants = [v.split("=", 1) for v in a.variants]
seeds = [s for s in a.seeds.split(",") if s]

def one(name, body, seed):
    path = os.path.join(a.out, f"{name}-{seed}.json")
    if not os.path.exists(path):
        r = subprocess.run([a.bin, seed, body], check=True, capture_output=True, text=True)
        with open(path, "w") as f:
            f.write(r.stdout)
    with open(path) as f:
        return name, seed, json.loads(f.read())

with cf.ThreadPoolExecutor(a.jobs) as ex:
    results = list(ex.map(lambda t: one(*t), [(n, b, s) for n, b in variants for s in seeds]))

print("| variant | network | seed | success@100 | J(100)/J(0) | success@300 | J(300)/J(0) | kept at episode | train s |")
print("|---|---|---|---|---|---|---|---|---|")
for name, _ in variants:
    rows = [(s, d) for n, s, d in results if n == name]
    for which in ("selected", "last"):
        for s, d in rows:
            r1, r3 = d[f"{which}_T100"], d[f"{which}_T300"]
            kept = d["best"]["episodes"] if which == "selected" and d.get("best") else "-"
            print(f"| {name} | {which} | {s} | {r1['success']:.3f} | {r1['j_ratio']:.3f} | {r3['success']:.3f} | {r3['j_ratio']:.3f} | {kept} | {d['train_s']:.0f} |")
        w1 = min(rows, key=lambda sd: sd[1][f"{which}_T100"]["success"])
        w3 = min(rows, key=lambda sd: sd[1][f"{which}_T300"]["success"])
        print(f"| {name} | {which} | **worst (seed {w1[0]} @100, seed {w3[0]} @300)** | **{w1[1][f'{which}_T100']['success']:.3f}** | | **{w3[1][f'{which}_T300']['success']:.3f}** | | | |")
