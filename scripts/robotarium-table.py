#!/usr/bin/env python3
"""The learned leader (1 leader, 5 followers, models/default-seedS.json or --model) on GRITSbots, per
training seed, in two worlds:

- `world`: the swarm's unicycle world (`swarm eval --kinematics unicycle`, the arena code the
  world process runs; the waypoint phase, barrier certificates on clarabel, solved as the
  scenario's `[run] certificate` says: by default as `rps` solves them), held-out starts
  0.. of the evaluation stream, success and chi at 100 and 300 model steps; the baselines
  `drive` and `greedy` beside them;
- `rps`: the Robotarium's own simulator running the exported script (`swarm export
  robotarium`, then `python3 main.py --starts`), the first N held-out starts, success and chi at
  300 model steps, and the error counts the Robotarium reports (boundary, collision, actuator)
  with the current Robotarium's stricter collision check computed from the poses.

Usage: scripts/robotarium-table.py world|rps [--swarm PATH] [--python PY] [--seeds 0,1,2,3,4]
       [--episodes 200] [--starts 10] [--model models/default-seed{S}.json] [--baselines drive,greedy]
       [--out bench-results/robotarium]
       scripts/robotarium-table.py table [--out bench-results/robotarium]

`world` and `rps` write OUT-world.csv / OUT-rps.csv (they can run at the same time, one core
each); `table` writes OUT.md from both. `rps --baselines drive,greedy` runs the exported
script's leaders on those baselines (`main.py --leader`) instead of the networks; give it its own
--out, then copy its rows to OUT-rps-baselines.csv, which `table` reads beside the seeds' files.
"""
import argparse, csv, json, os, subprocess, sys, tempfile, time

ap = argparse.ArgumentParser()
ap.add_argument("part", choices=["world", "rps", "table"])
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--python", default=os.environ.get("SWARM_PYTHON", "python3"))
ap.add_argument("--seeds", default="0,1,2,3,4")
ap.add_argument("--episodes", type=int, default=200)
ap.add_argument("--starts", type=int, default=10)
ap.add_argument("--first", type=int, default=0, help="rps: skip the first K held-out starts (to add to an earlier run)")
ap.add_argument("--baselines", default=None, help="world: the baselines beside the seeds (default drive,greedy); rps: run these instead of the seeds' networks")
ap.add_argument("--model", default="models/default-seed{S}.json", help="the network of seed {S}")
ap.add_argument("--scenario", default=None, help="a scenario file (a team: scenarios/bodies/leaders-2.toml)")
ap.add_argument("--horizons", default="100,300")
ap.add_argument("--out", default="bench-results/robotarium")
a = ap.parse_args()
seeds = [int(s) for s in a.seeds.split(",")]
scenario = [a.scenario] if a.scenario else []


def write_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {path}", file=sys.stderr)


def world():
    rows = []
    policies = [(f"seed {s}", a.model.replace("{S}", str(s))) for s in seeds] + [(b, b) for b in (a.baselines if a.baselines is not None else "drive,greedy").split(",") if b]
    for name, policy in policies:
        for horizon in [int(h) for h in a.horizons.split(",")]:
            t = time.time()
            args = [a.swarm, "eval", *scenario, "--policy", policy, "--kinematics", "unicycle", "--horizon", str(horizon),
                    "--episodes", str(a.episodes), "--json"]
            r = json.loads(subprocess.run(args, check=True, capture_output=True, text=True).stdout.strip().splitlines()[-1])
            rows.append({"policy": name, "horizon": horizon, "episodes": a.episodes, "success": r["success"],
                         "chi": r["chi"], "seconds": round(time.time() - t, 1)})
            print(rows[-1], file=sys.stderr)
    write_csv(f"{a.out}-world.csv", rows)


def rps():
    """The seeds' networks, or with --baselines given the baselines (the script's --leader: the
    swarm's `greedy` is the script's `one-step`), on the first held-out starts."""
    rows = []
    runs = [(f"seed {s}", s, "network") for s in seeds] if a.baselines is None else \
        [(b, seeds[0], {"greedy": "one-step"}.get(b, b)) for b in a.baselines.split(",") if b]
    for name, s, leader in runs:
        with tempfile.TemporaryDirectory() as d:
            subprocess.run([a.swarm, "export", "robotarium", *scenario, "--policy", a.model.replace("{S}", str(s)), "--out", d,
                            "--horizon", "300", "--starts", str(a.first + a.starts)], check=True, capture_output=True)
            with open(f"{d}/starts.json") as f:
                starts = json.load(f)[a.first:]
            with open(f"{d}/starts.json", "w") as f:
                json.dump(starts, f)
            t = time.time()
            r = subprocess.run([a.python, f"{d}/main.py", "--starts", f"{d}/starts.json", "--leader", leader], check=True,
                               capture_output=True, text=True)
            eps = [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]
        n = len(eps)
        rows.append({
            "policy": name, "horizon": 300, "episodes": n,
            "success": sum(e["success"] for e in eps) / n, "chi": sum(e["chi"] for e in eps) / n,
            "boundary": sum(e["errors"]["boundary"] for e in eps), "collision": sum(e["errors"]["collision"] for e in eps),
            "actuator": sum(e["errors"]["actuator"] for e in eps), "strict_collisions": sum(e["strict_collisions"] for e in eps),
            "min_centre_distance": round(min(e["min_centre_distance"] for e in eps), 4),
            "min_wall_margin": round(min(e["min_wall_margin"] for e in eps), 4),
            "arrived": sum(e["arrived"] for e in eps), "seconds": round(time.time() - t, 1),
        })
        print(rows[-1], file=sys.stderr)
    write_csv(f"{a.out}-rps{f'-from{a.first}' if a.first else ''}.csv", rows)


def table():
    def read(part):
        path = f"{a.out}-{part}.csv"
        return list(csv.DictReader(open(path))) if os.path.exists(path) else []
    w = read("world")
    # the rps runs of this output (the first starts, and those added with --first), joined per policy
    r = {}
    for x in read("rps") + [y for k in range(1, 1000) for y in read(f"rps-from{k}")] + read("rps-baselines"):
        n = int(x["episodes"])
        if x["policy"] not in r:
            r[x["policy"]] = dict(x, episodes=0, success=0.0, chi=0.0, arrived=0, seconds=0.0, boundary=0, collision=0,
                                  actuator=0, strict_collisions=0, min_centre_distance=9.0, min_wall_margin=9.0)
        t = r[x["policy"]]
        for k in ("success", "chi"):
            t[k] = (t[k] * t["episodes"] + float(x[k]) * n) / (t["episodes"] + n)
        for k in ("boundary", "collision", "actuator", "strict_collisions", "arrived"):
            t[k] += int(x[k])
        for k in ("min_centre_distance", "min_wall_margin"):
            t[k] = min(t[k], float(x[k]))
        t["seconds"] += float(x["seconds"])
        t["episodes"] += n
    r = list(r.values())
    who = f"the scenario `{a.scenario}`" if a.scenario else "one leader, five followers"
    out = ["# Learned leaders on GRITSbots", "",
           f"Written by `scripts/robotarium-table.py` (its docstring says how): {who}, the scenario's success radius;",
           f"`{a.model.replace('{S}', 'S')}`.", ""]
    if w:
        out += [f"## The swarm's unicycle world (`swarm eval --kinematics unicycle`, the scenario's certificate, by default solved as `rps` solves it; {w[0]['episodes']} held-out starts)", "",
                "| policy | success@100 | success@300 | chi@300 |", "|---|---|---|---|"]
        by = {(x["policy"], x["horizon"]): x for x in w}
        cell = lambda x, k: f"{float(x[k]):.3f}" if x else "-"
        for p in dict.fromkeys(x["policy"] for x in w):
            h1, h3 = by.get((p, "100")), by.get((p, "300"))
            out.append(f"| {p} | {cell(h1, 'success')} | {cell(h3, 'success')} | {cell(h3, 'chi')} |")
        learned = [x for x in w if x["policy"].startswith("seed") and x["horizon"] == "300"]
        if learned:
            worst = min(learned, key=lambda x: float(x["success"]))
            out += ["", f"Worst seed at 300 steps: {worst['policy']} ({float(worst['success']):.3f}).", ""]
    if r:
        out += ["## The Robotarium's simulator (`rps`, PyPI 0.0.0) on the exported script, the first held-out starts", "",
                "| policy | starts | success@300 | chi@300 | boundary | collision | actuator | strict collisions | closest centres (m) | smallest wall margin (m) | arrived |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in r:
            out.append(f"| {x['policy']} | {x['episodes']} | {float(x['success']):.3f} | {float(x['chi']):.3f} | {x['boundary']} | {x['collision']} | "
                       f"{x['actuator']} | {x['strict_collisions']} | {x['min_centre_distance']} | {x['min_wall_margin']} | {x['arrived']}/{x['episodes']} |")
        worst = min([x for x in r if x["policy"].startswith("seed")] or r, key=lambda x: float(x["success"]))
        out += ["", f"Worst seed: {worst['policy']} ({float(worst['success']):.3f}).", ""]
    open(f"{a.out}.md", "w").write("\n".join(out) + "\n")
    print(f"wrote {a.out}.md", file=sys.stderr)


{"world": world, "rps": rps, "table": table}[a.part]()
