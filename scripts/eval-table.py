#!/usr/bin/env python3
"""Measures the policy table of docs/results.md with `swarm eval` in the ideal model (1000 held-out episodes, T = 100 and 300).

Usage: scripts/eval-table.py [--swarm PATH] [--scenario S.toml] [--label L] [--seeds 0,1,2,3,4]
                             [--episodes 1000] [--out DIR] [--models DIR] [--jobs 2]
Trains a Q-network of the scenario (default: the embedded one) with each training seed (in process
unless --processes; both give the same weights bit for bit), evaluates every baseline and every
trained network, writes DIR/eval-table-L.csv (raw numbers), keeps the networks as
MODELS/L-seedS.json and prints a markdown table: one row per baseline, one per training seed,
the mean and the worst seed.
"""
import argparse, concurrent.futures as cf, csv, json, os, statistics, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--seeds", default="0,1,2,3,4")
ap.add_argument("--models", default=None, help="folder for the trained networks (default: --out)")
ap.add_argument("--jobs", type=int, default=2, help="trainings run at once")
ap.add_argument("--episodes", type=int, default=1000)
ap.add_argument("--out", default="bench-results")
ap.add_argument("--processes", action="store_true", help="train through the robot and learner processes")
ap.add_argument("--train-args", default="", help="extra arguments for swarm train")
ap.add_argument("--label", default="default")
ap.add_argument("--baselines", default="random,greedy,drive,plan")
ap.add_argument("--scenario", default=None, help="scenario file for training (its [train] options)")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)

def ev(policy, horizon):
    scenario = [a.scenario] if a.scenario else []
    r = subprocess.run([a.swarm, "eval"] + scenario + ["--policy", policy, "--engine", "ideal", "--episodes", str(a.episodes), "--horizon", str(horizon), "--json"], check=True, capture_output=True, text=True)
    return json.loads(r.stdout)

rows = []
for b in [x for x in a.baselines.split(",") if x]:
    for T in (100, 300):
        r = ev(b, T); r["policy"] = b; r["train_seed"] = ""; rows.append(r)
        print(f"{b} T={T}: {r['success']:.3f}", file=sys.stderr)

def trained(seed):
    tag = a.label.replace(" ", "_")
    scenario = [a.scenario] if a.scenario else []
    if a.processes:
        d = os.path.join(a.out, f"train-{tag}-{seed}")
        subprocess.run([a.swarm, "train"] + scenario + ["--seed", seed, "--out", d, "--no-eval", "--no-record"] + a.train_args.split(), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return os.path.join(d, "qnet.json")
    q = os.path.join(a.models or a.out, f"{tag}-seed{seed}.json")
    os.makedirs(os.path.dirname(q), exist_ok=True)
    subprocess.run([a.swarm, "train"] + scenario + ["--in-process", "--seed", seed, "--out", q, "--no-eval"] + a.train_args.split(), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return q

seeds = [s for s in a.seeds.split(",") if s]
with cf.ThreadPoolExecutor(a.jobs) as ex:
    qs = list(ex.map(trained, seeds))
for seed, q in zip(seeds, qs):
    for T in (100, 300):
        r = ev(q, T); r["policy"] = a.label; r["train_seed"] = seed; rows.append(r)
        print(f"{a.label} seed {seed} T={T}: {r['success']:.3f}", file=sys.stderr)

keys = ["policy", "train_seed", "horizon", "episodes", "success", "success_low", "success_high", "chi", "j_ratio", "median_first_success", "ever_success"]
path = os.path.join(a.out, f"eval-table-{a.label.replace(' ', '_')}.csv")
with open(path, "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys); w.writeheader()
    for r in rows: w.writerow({k: r.get(k) for k in keys})

def fmt(rs, T):
    rs = [r for r in rs if r["horizon"] == T]
    if len(rs) == 1:
        r = rs[0]
        med = r["median_first_success"]
        return f"{r['success']:.3f} [{r['success_low']:.3f}, {r['success_high']:.3f}] | {r['chi']:.3f} | {r['j_ratio']:.3f} | {med if med is not None else '-'}"
    m = lambda k: statistics.mean(r[k] for r in rs)
    sd = lambda k: statistics.stdev(r[k] for r in rs)
    meds = [r["median_first_success"] for r in rs if r["median_first_success"] is not None]
    med = f"{statistics.mean(meds):.0f}" if meds else "-"
    return f"{m('success'):.3f} ± {sd('success'):.3f} | {m('chi'):.3f} ± {sd('chi'):.3f} | {m('j_ratio'):.3f} ± {sd('j_ratio'):.3f} | {med}"

print("| policy | success@100 [95% CI] | chi(100) | J(100)/J(0) | first success | success@300 | chi(300) | J(300)/J(0) | first success |")
print("|---|---|---|---|---|---|---|---|---|")
names = []
for r in rows:
    if r["policy"] not in names: names.append(r["policy"])
for n in names:
    rs = [r for r in rows if r["policy"] == n]
    if n != a.label:
        print(f"| {n} | {fmt(rs, 100)} | {fmt(rs, 300)} |")
        continue
    for seed in seeds:
        one = [r for r in rs if r["train_seed"] == seed]
        print(f"| {a.label}, training seed {seed} | {fmt(one, 100)} | {fmt(one, 300)} |")
    if len(seeds) > 1:
        print(f"| {a.label}, mean ± sd of {len(seeds)} seeds | {fmt(rs, 100)} | {fmt(rs, 300)} |")
        worst = min(seeds, key=lambda s: tuple(r["success"] for r in sorted(rs, key=lambda r: r["horizon"]) if r["train_seed"] == s))
        one = [r for r in rs if r["train_seed"] == worst]
        print(f"| **{a.label}, worst seed ({worst})** | {fmt(one, 100)} | {fmt(one, 300)} |")
print(f"\nraw numbers: {path}", file=sys.stderr)
