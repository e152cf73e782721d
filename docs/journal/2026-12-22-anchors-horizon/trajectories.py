#!/usr/bin/env python3
"""Draws held-out episodes of several policies at one anchor in the ideal model: the leader's
path (red), each follower's path (blue, its last position a dot) and the success circle (green).
From the repository's root, with the release binary on PATH and matplotlib installed:
docs/journal/2026-12-22-anchors-horizon/trajectories.py X,Y EPISODES POLICIES OUT.png
e.g. ... 1.65,0.575 0,1,2 models/anywhere-seed0.json,plan,search trajectories.png"""
import json, subprocess, sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def rollout(policy, anchor, episode):
    cmd = ["swarm", "rollout", "scenarios/anchors/anywhere.toml", "--policy", policy, "--anchor", anchor,
           "--episode", str(episode), "--horizon", "300", "--engine", "ideal"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        sys.exit(f"trajectories: {' '.join(cmd)} failed: {r.stderr.strip()}")
    return [json.loads(l) for l in r.stdout.splitlines() if l.startswith("{")]


def main():
    anchor, episodes, policies, out = sys.argv[1], [int(e) for e in sys.argv[2].split(",")], sys.argv[3].split(","), sys.argv[4]
    ax0, ay0 = (float(v) for v in anchor.split(","))
    fig, axs = plt.subplots(len(episodes), len(policies), figsize=(4 * len(policies), 2.9 * len(episodes)), squeeze=False)
    for i, e in enumerate(episodes):
        for j, pol in enumerate(policies):
            rows = rollout(pol, anchor, e)
            ax = axs[i][j]
            ax.set_xlim(0, 3), ax.set_ylim(0, 2), ax.set_aspect("equal")
            lead = [r["leaders"][0] for r in rows]
            ax.plot([p[0] for p in lead], [p[1] for p in lead], "r-", lw=0.7)
            for k in range(len(rows[0]["followers"])):
                f = [r["followers"][k] for r in rows]
                ax.plot([p[0] for p in f], [p[1] for p in f], "b-", lw=0.5)
                ax.plot(f[-1][0], f[-1][1], "bo", ms=3)
            ax.add_patch(plt.Circle((ax0, ay0), 0.5, fill=False, color="g"))
            ok = all((x - ax0) ** 2 + (y - ay0) ** 2 <= 0.25 for x, y in rows[-1]["followers"])
            ax.set_title(f"{pol.split('/')[-1]}, episode {e}: {'herded' if ok else 'not herded'} @300", fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    main()
