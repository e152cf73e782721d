#!/usr/bin/env python3
"""Plots the learning curves of a learner variant: held-out success (the learner's validation
stream: starts disjoint from training and from evaluation) against episodes trained, one line per
training seed, at T = 100 and at T = 300, with the network each seed kept marked.

Usage: scripts/learning-curves.py [--variant default] [--dir bench-results/learner] [--out docs/learning-curves.png]
Reads DIR/VARIANT-<seed>.json as scripts/learner-table.py writes them.
"""
import argparse, glob, json, os
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt

ap = argparse.ArgumentParser()
ap.add_argument("--variant", default="default")
ap.add_argument("--dir", default="bench-results/learner")
ap.add_argument("--out", default="docs/learning-curves.png")
a = ap.parse_args()
files = sorted(glob.glob(os.path.join(a.dir, f"{a.variant}-*.json")))
if not files:
    raise SystemExit(f"no {a.variant}-*.json in {a.dir}: run scripts/learner-table.py first")
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
for path in files:
    d = json.load(open(path))
    curve = d["curve"]
    xs = [c[0] for c in curve]
    for ax, k, T in ((axes[0], 1, 100), (axes[1], 2, 300)):
        line, = ax.plot(xs, [c[k] for c in curve], lw=1.2, label=f"seed {d['seed']}")
        if d.get("best"):
            b = d["best"]
            ax.plot([b["episodes"]], [b["success" if T == 100 else "success_long"]], "o", color=line.get_color())
for ax, T in ((axes[0], 100), (axes[1], 300)):
    ax.set_title(f"success@{T} on the validation stream (held-out starts)")
    ax.set_xlabel("episodes trained")
    ax.grid(alpha=0.3)
    ax.set_ylim(-0.02, 1.02)
axes[0].set_ylabel("fraction of episodes with every follower within 0.5 m")
axes[0].legend(loc="lower right")
fig.suptitle(f"learner '{a.variant}': online network every 100 episodes; dot = the network kept (qnet.json)")
fig.tight_layout()
os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
fig.savefig(a.out, dpi=110)
print(a.out)
