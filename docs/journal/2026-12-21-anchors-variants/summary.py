"""Counts, per line of screen-ideal.txt (or of screen.py's output), the anchors meeting the goal
against the search bound (its success@300 copied from bench-results/anchors-anywhere-search.csv), and the mean success@300
at the walls' middles and inside. Usage: summary.py screen-ideal.txt"""
import re, sys
bound = {(0.0,0.0):1.0,(3.0,2.0):1.0,(1.5,0.0):0.96,(1.5,2.0):0.915,(0.0,1.0):0.67,(3.0,1.0):0.675,(1.5,1.0):0.395,
 (1.615,0.784):0.34,(2.328,0.704):0.65,(1.525,0.781):0.26,(1.297,1.663):0.75,(0.549,0.923):0.605,(0.84,0.789):0.715}
for line in open(sys.argv[1]):
    if line.startswith("#") or not line.strip(): continue
    name, *cells = line.split()
    vals = {}
    for c in cells:
        m = re.match(r"\(([\d.]+),([\d.]+)\):([\d.]+)", c); vals[(float(m[1]), float(m[2]))] = float(m[3])
    met = sum(1 for k, v in vals.items() if v >= 0.9 * bound[k] and (bound[k] < 0.95 or v >= 0.95))
    walls = [vals[k] for k in [(1.5,0.0),(1.5,2.0),(0.0,1.0),(3.0,1.0)]]
    inside = [vals[k] for k in list(bound)[6:]]
    print(f"{name:45s} met {met:2d}/13  walls' middles mean {sum(walls)/4:.3f}  centre+inside mean {sum(inside)/len(inside):.3f}")
