"""Counts, per line of screen-ideal.txt (or of screen.py's output), the anchors meeting the goal
against the search bound (bench-results/anchors-anywhere-search.csv), and the mean success@300
at the walls' middles and inside. Usage: summary.py screen-ideal.txt [BOUND.csv] (the bound of another
measurement, e.g. ../2026-12-21-demonstrations/bound-ideal.csv, the bound in the ideal model)"""
import csv, os, re, sys

from screen import AA, ROOT

with open(sys.argv[2] if len(sys.argv) > 2 else os.path.join(ROOT, "bench-results", "anchors-anywhere-search.csv")) as f:
    bound = {(float(r["x"]), float(r["y"])): float(r["success300"]) for r in csv.DictReader(f)}
walls_at = [(x, y) for k, x, y in AA.anchors() if k == "mid"]
inside_at = [(x, y) for k, x, y in AA.anchors() if k in ("centre", "uniform")]
for line in open(sys.argv[1]):
    if line.startswith("#") or not line.strip(): continue
    name, *cells = line.split()
    vals = {}
    for c in cells:
        m = re.match(r"\(([\d.]+),([\d.]+)\):([\d.]+)", c); vals[(float(m[1]), float(m[2]))] = float(m[3])
    met = sum(1 for k, v in vals.items() if AA.meets300(v, bound[k]))
    walls = [vals[k] for k in walls_at]
    inside = [v for k, v in vals.items() if k in inside_at]
    print(f"{name:45s} met {met:2d}/13  walls' middles mean {sum(walls)/4:.3f}  centre+inside mean {sum(inside)/len(inside):.3f}")
