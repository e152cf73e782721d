#!/usr/bin/env python3
"""Fine-tunes networks in the world they run in: for every team size L and training seed S,
`swarm train SCENARIO --init INIT --seed S --in-process`, the network written to OUT/NAME
(SCENARIO, INIT and NAME with {L} and {S} filled in). By default the team networks in rapier
discs: scenarios/bodies/leaders-L.toml from models/leaders-L-seedS.json to
models/bodies-leaders-L-seedS.json. The leader on GRITSbots:
`--leaders 1 --scenario scenarios/robotarium/leader.toml --init models/default-seed{S}.json
--name robotarium-seed{S}.json`.

Usage: scripts/bodies-train.py [--swarm PATH] [--leaders 2,3,4] [--seeds 0,1,2,3,4] [--jobs 2]
       [--scenario T] [--init T] [--name T] [--out models]

Prints one JSON line per training (its wall time and the evaluation at its end, 1000 held-out
episodes in the discs at the scenario's radius).
"""
import argparse, json, os, subprocess, sys, tempfile
from concurrent.futures import ThreadPoolExecutor

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--leaders", default="2,3,4")
ap.add_argument("--seeds", default="0,1,2,3,4")
ap.add_argument("--jobs", type=int, default=2)
ap.add_argument("--scenario", default="scenarios/bodies/leaders-{L}.toml")
ap.add_argument("--init", default="models/leaders-{L}-seed{S}.json")
ap.add_argument("--name", default="bodies-leaders-{L}-seed{S}.json")
ap.add_argument("--out", default="models")
a = ap.parse_args()


def train(job):
    leaders, seed = job
    with tempfile.TemporaryDirectory() as d:
        fill = lambda t: t.replace("{L}", str(leaders)).replace("{S}", str(seed))
        args = [a.swarm, "train", fill(a.scenario), "--init", fill(a.init), "--seed", str(seed), "--in-process", "--out", d, "--json"]
        r = subprocess.run(args, check=True, capture_output=True, text=True)
        j = json.loads(r.stdout.strip().splitlines()[-1])
        os.replace(os.path.join(d, "qnet.json"), os.path.join(a.out, fill(a.name)))
    line = dict(leaders=leaders, seed=seed, wall_s=round(j["wall_s"], 1), success=j["eval"]["success"], chi=j["eval"]["chi"],
                radius=j["eval"]["radius"], world=j["eval"]["world"])
    print(json.dumps(line), flush=True)
    return line


jobs = [(int(l), int(s)) for l in a.leaders.split(",") for s in a.seeds.split(",")]
with ThreadPoolExecutor(a.jobs) as pool:
    list(pool.map(train, jobs))
