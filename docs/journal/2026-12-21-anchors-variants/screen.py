#!/usr/bin/env python3
"""Screens policies at 13 of the 29 anchors of scripts/anchors-anywhere.py, 1000 held-out episodes
@300 each, in the world given first (`ideal` or `rapier`), two evaluations at a time. From the
repository's root: docs/journal/2026-12-21-anchors-variants/screen.py ideal P1.json [P2.json ...]"""
import importlib.util, json, os, subprocess, sys
from concurrent.futures import ThreadPoolExecutor

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..")


def anchors_anywhere():
    """scripts/anchors-anywhere.py as a module: its anchors and its goal."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    spec = importlib.util.spec_from_file_location("anchors_anywhere", os.path.join(ROOT, "scripts", "anchors-anywhere.py"))
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


AA = anchors_anywhere()
# two opposite corners, the four walls' middles, the centre and the first six inside anchors
all_anchors = AA.anchors()
anchors = [(x, y) for k, x, y in all_anchors if (x, y) in [(0.0, 0.0), (3.0, 2.0)] or k in ("mid", "centre")]
anchors += [(x, y) for k, x, y in all_anchors if k == "uniform"][:6]


def ev(engine, job):
    p, (x, y) = job
    cmd = ["swarm", "eval", "scenarios/anchors/anywhere.toml", "--policy", p, "--anchor", f"{x},{y}",
           "--episodes", "1000", "--horizon", "300", "--engine", engine, "--json"]
    r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "RAYON_NUM_THREADS": "1"})
    if r.returncode:
        return p, (x, y), r.stderr.strip()[-200:]
    return p, (x, y), json.loads(r.stdout.strip().splitlines()[-1])


def main():
    engine = sys.argv[1]
    pols = sys.argv[2:]
    jobs = [(p, a) for p in pols for a in anchors]
    with ThreadPoolExecutor(2) as ex:
        res = list(ex.map(lambda j: ev(engine, j), jobs))
    for p in pols:
        row = [r for r in res if r[0] == p]
        print(p, " ".join(f"({x},{y}):{(v.get('success') if isinstance(v, dict) else v)}" for _, (x, y), v in row))


if __name__ == "__main__":
    main()
