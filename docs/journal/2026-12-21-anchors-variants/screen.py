#!/usr/bin/env python3
"""Screens policies at 13 of the 29 anchors of scripts/anchors-anywhere.py, 1000 held-out episodes
@300 each, in the world given first (`ideal` or `rapier`), two evaluations at a time. From the
repository's root: docs/journal/2026-12-21-anchors-variants/screen.py ideal P1.json [P2.json ...]"""
import json, os, random, subprocess, sys
from concurrent.futures import ThreadPoolExecutor
W, H = 3.0, 2.0
rng = random.Random(29)
uni = [(round(rng.uniform(0.3, W - 0.3), 3), round(rng.uniform(0.3, H - 0.3), 3)) for _ in range(20)]
anchors = [(0.0, 0.0), (3.0, 2.0), (1.5, 0.0), (1.5, 2.0), (0.0, 1.0), (3.0, 1.0), (1.5, 1.0)] + uni[:6]
engine = sys.argv[1]
pols = sys.argv[2:]
def ev(job):
    p, (x, y) = job
    cmd = ["swarm", "eval", "scenarios/anchors/anywhere.toml", "--policy", p, "--anchor", f"{x},{y}",
           "--episodes", "1000", "--horizon", "300", "--engine", engine, "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "RAYON_NUM_THREADS": "1"})
    if r.returncode:
        return p, (x, y), r.stderr.strip()[-200:]
    return p, (x, y), json.loads(r.stdout.strip().splitlines()[-1])
jobs = [(p, a) for p in pols for a in anchors]
with ThreadPoolExecutor(2) as ex:
    res = list(ex.map(ev, jobs))
for p in pols:
    row = [r for r in res if r[0] == p]
    print(p, " ".join(f"({x},{y}):{(v.get('success') if isinstance(v, dict) else v)}" for _, (x, y), v in row))
