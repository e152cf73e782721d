#!/usr/bin/env python3
"""The learned leaders and the baselines in each world: the ideal model (points) and the
rapier world of discs that collide, in process (`swarm eval --engine ... --collisions ...`, the
arena code the world process runs), on the 1000 held-out starts of the evaluation stream.

Usage: scripts/bodies-table.py [--swarm PATH] [--seeds 0,1,2,3,4] [--leaders 1,2,3,4]
       [--episodes 1000] [--models models] [--tag ''] [--baselines drive,greedy,split]
       [--out bench-results/bodies]

For every team size L (1: the embedded default and models/default-seedS.json; L > 1:
scenarios/leaders-L.toml and models/leaders-L-seedS.json, or MODELS/<tag>leaders-L-seedS.json),
every world, every radius (0.5 m; for teams also the density rule r = 0.5 m x sqrt(F / 5)) and
horizon (100; for one leader also 300): success, chi and J(T)/J(0) per training seed, the worst
seed named, and the baselines beside them. Writes OUT.md and OUT.csv.
"""
import argparse, csv, json, os, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--seeds", default="0,1,2,3,4")
ap.add_argument("--leaders", default="1,2,3,4")
ap.add_argument("--episodes", type=int, default=1000)
ap.add_argument("--models", default="models")
ap.add_argument("--tag", default="", help="model file prefix, e.g. 'bodies-' for models/bodies-leaders-2-seed0.json")
ap.add_argument("--worlds", default="ideal,rapier")
ap.add_argument("--baselines", default="drive,greedy,split")
ap.add_argument("--out", default="bench-results/bodies")
ap.add_argument("--from-csv", nargs="*", default=None,
                help="write OUT.md and OUT.csv from these CSV files of earlier runs instead of running")
a = ap.parse_args()

WORLDS = {"ideal": ["--engine", "ideal"], "rapier": ["--engine", "rapier", "--collisions", "on"]}
WORLD_NAMES = {"ideal": "ideal model (points)", "rapier": "rapier discs, collisions on"}


def scenario(leaders):
    return [] if leaders == 1 else [f"scenarios/leaders-{leaders}.toml"]


def model(leaders, seed):
    name = "default" if leaders == 1 else f"leaders-{leaders}"
    return f"{a.models}/{a.tag}{name}-seed{seed}.json"


def evaluate(leaders, policy, world, rule, horizon):
    args = [a.swarm, "eval", *scenario(leaders), "--policy", policy, *WORLDS[world], "--radius-rule", rule,
            "--horizon", str(horizon), "--episodes", str(a.episodes), "--json"]
    r = subprocess.run(args, check=True, capture_output=True, text=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


rows = []
seeds = [int(s) for s in a.seeds.split(",")]
for path in a.from_csv or []:
    with open(path) as f:
        for r in csv.DictReader(f):
            for k in ("leaders", "followers", "horizon"):
                r[k] = int(r[k])
            for k in ("radius", "success", "chi", "j_ratio"):
                r[k] = float(r[k])
            rows.append(r)
for leaders in [] if a.from_csv is not None else [int(x) for x in a.leaders.split(",")]:
    rules = ["fixed"] if leaders == 1 else ["fixed", "density"]
    horizons = [100, 300] if leaders == 1 else [100]
    baselines = [b for b in a.baselines.split(",") if b and not (b == "split" and leaders == 1)]
    for world in a.worlds.split(","):
        for rule in rules:
            for horizon in horizons:
                runs = [(f"seed {s}", model(leaders, s)) for s in seeds] + [(b, b) for b in baselines]
                for who, policy in runs:
                    r = evaluate(leaders, policy, world, rule, horizon)
                    row = dict(leaders=leaders, followers=5 * leaders, world=world, radius=round(r["radius"], 3), horizon=horizon,
                               policy=who, success=r["success"], chi=r["chi"], j_ratio=r["j_ratio"])
                    rows.append(row)
                    print(json.dumps(row), file=sys.stderr, flush=True)

os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
with open(a.out + ".csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)

lines = [f"success@T on {a.episodes} held-out episodes (`swarm eval`, in process), per training seed; "
         f"models `{a.models}/{a.tag}*`; written by `scripts/bodies-table.py`.", ""]
names = [b for b in a.baselines.split(",") if b and any(r["policy"] == b for r in rows)]
lines.append("| leaders + followers | world | r (m) | T | " + " | ".join(f"seed {s}" for s in seeds) + " | worst seed |"
             + "".join(f" {b} |" for b in names))
lines.append("|" + "---|" * (5 + len(seeds) + len(names)))
keys = []
for r in rows:
    k = (r["leaders"], r["world"], r["radius"], r["horizon"])
    if k not in keys:
        keys.append(k)
for k in keys:
    mine = [r for r in rows if (r["leaders"], r["world"], r["radius"], r["horizon"]) == k]
    by = {r["policy"]: r for r in mine}
    learned = [(s, by[f"seed {s}"]["success"]) for s in seeds if f"seed {s}" in by]
    worst = min(learned, key=lambda x: x[1]) if learned else None
    cells = [f"{by[f'seed {s}']['success']:.3f}" if f"seed {s}" in by else "-" for s in seeds]
    base = [f"{by[b]['success']:.3f}" if b in by else "-" for b in names]
    w = f"**{worst[0]}: {worst[1]:.3f}**" if worst else "-"
    lines.append(f"| {k[0]} + {5 * k[0]} | {WORLD_NAMES[k[1]]} | {k[2]} | {k[3]} | " + " | ".join(cells) + f" | {w} |"
                 + "".join(f" {b} |" for b in base))
with open(a.out + ".md", "w") as f:
    f.write("\n".join(lines) + "\n")
print("\n".join(lines))
