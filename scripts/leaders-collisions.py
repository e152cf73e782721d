#!/usr/bin/env python3
"""The team networks in the rapier world with collisions on, next to the ideal model on the same
starts, through the processes (`swarm run`); and the success radius that the discs allow.

Usage: scripts/leaders-collisions.py [--swarm PATH] [--seeds 0,1,2,3,4] [--leaders 2,3,4]
       [--episodes 200] [--arenas 4] [--out bench-results/leaders-collisions]

Writes OUT.md and OUT.csv: per team size and training seed, success@100 and chi(100) with the
ideal model (points) and with rapier discs that collide (`--collisions on`).

The radius: the discs (radius `robot_radius` of the scenario) cannot overlap each other or the
walls, so their centres cannot all come closer to the corner than the smallest circle around
the corner that holds F centres of non-overlapping discs inside the arena. That circle is
bounded here by the best of many hexagonal packings against the two walls (lattice rows
parallel to either wall, every offset of the first row): the F lattice points nearest the
corner, and the largest of their distances.
"""
import argparse, csv, json, math, os, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--seeds", default="0,1,2,3,4")
ap.add_argument("--leaders", default="2,3,4")
ap.add_argument("--episodes", type=int, default=200)
ap.add_argument("--arenas", type=int, default=4)
ap.add_argument("--out", default="bench-results/leaders-collisions")
a = ap.parse_args()


def run(scenario, policy, engine, collisions):
    out = f"/tmp/leaders-collisions-{os.getpid()}"
    subprocess.run(["rm", "-rf", out])
    args = [a.swarm, "run", scenario, "--policy", policy, "--engine", engine, "--collisions", collisions,
            "--episodes", str(a.episodes // a.arenas * a.arenas), "--arenas", str(a.arenas), "--out", out, "--no-record", "--json"]
    r = subprocess.run(args, check=True, capture_output=True, text=True)
    s = json.loads(r.stdout)
    subprocess.run(["rm", "-rf", out])
    return s["metrics"]


def packing_radius(n, rho, width, height):
    """The smallest radius around the corner (0, 0) holding n disc centres of a hexagonal
    packing of discs of radius rho that stay inside the arena."""
    best = math.inf
    d = 2 * rho
    for rows_along_x in (True, False):
        for k in range(40):
            shift = d * k / 40
            pts = []
            for j in range(30):
                y = rho + j * d * math.sqrt(3) / 2
                off = rho + ((shift + (d / 2 if j % 2 else 0)) % d)
                if off - d >= rho - 1e-12:
                    off -= d
                for i in range(30):
                    x = off + i * d
                    px, py = (x, y) if rows_along_x else (y, x)
                    if rho - 1e-12 <= px <= width - rho and rho - 1e-12 <= py <= height - rho:
                        pts.append(math.hypot(px, py))
            pts.sort()
            if len(pts) >= n:
                best = min(best, pts[n - 1])
    return best


rows = []
for L in [int(x) for x in a.leaders.split(",") if x]:
    scenario = f"scenarios/leaders-{L}.toml"
    for seed in [s for s in a.seeds.split(",") if s]:
        policy = f"models/leaders-{L}-seed{seed}.json"
        ideal = run(scenario, policy, "ideal", "off")
        discs = run(scenario, policy, "rapier", "on")
        row = {"leaders": L, "followers": 5 * L, "seed": seed, "episodes": discs["episodes"],
               "ideal_success": ideal["success"], "ideal_chi": ideal["chi"],
               "discs_success": discs["success"], "discs_chi": discs["chi"], "discs_j_ratio": discs["j_ratio"]}
        rows.append(row)
        print(f"{L} leaders seed {seed}: ideal {ideal['success']:.3f} chi {ideal['chi']:.3f}; discs {discs['success']:.3f} chi {discs['chi']:.3f}", file=sys.stderr)

os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
with open(a.out + ".csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0].keys()))
    w.writeheader()
    w.writerows(rows)
with open(a.out + ".md", "w") as f:
    f.write(f"Team networks through the processes (`swarm run`), {a.episodes} episodes of the evaluation stream, "
            f"{a.arenas} arenas per tick: the ideal model (points) and rapier discs of radius 0.055 m that collide.\n\n")
    f.write("| leaders + followers | training seed | success@100, ideal | chi(100), ideal | success@100, discs | chi(100), discs | J(100)/J(0), discs |\n|---|---|---|---|---|---|---|\n")
    for r in rows:
        f.write(f"| {r['leaders']} + {r['followers']} | {r['seed']} | {r['ideal_success']:.3f} | {r['ideal_chi']:.3f} | {r['discs_success']:.3f} | {r['discs_chi']:.3f} | {r['discs_j_ratio']:.3f} |\n")
    f.write("\nThe smallest radius around the corner that holds the followers' centres (hexagonal packing against both walls, discs of 0.055 m):\n\n")
    for F in (5, 10, 15, 20):
        # no packing of equal discs is denser than the hexagonal one (pi / sqrt(12)): the F
        # discs, inside the quarter disc of radius r + rho, need r + rho >= rho sqrt(4 F / 0.9069)
        low = 0.055 * math.sqrt(4 * F / (math.pi / math.sqrt(12))) - 0.055
        f.write(f"- {F} followers: the best packing found puts every centre within {packing_radius(F, 0.055, 3.0, 2.0):.3f} m; no packing within less than {low:.3f} m\n")
print(open(a.out + ".md").read())
