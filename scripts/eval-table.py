#!/usr/bin/env python3
"""Measures the README's policy table with `swarm eval` (1000 held-out episodes, T = 100 and 300).

Usage: scripts/eval-table.py [--swarm PATH] [--seeds 0,1,2] [--episodes 1000] [--out DIR]
Trains the paper's Q with each training seed (in process unless --processes), evaluates every
baseline and every trained Q, writes DIR/eval-table.csv (raw numbers) and prints a markdown table.
"""
import argparse, csv, json, os, statistics, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--seeds", default="0,1,2")
ap.add_argument("--episodes", type=int, default=1000)
ap.add_argument("--out", default="bench-results")
ap.add_argument("--processes", action="store_true", help="train through the robot and learner processes")
ap.add_argument("--train-args", default="", help="extra arguments for swarm train")
ap.add_argument("--label", default="paper Q")
ap.add_argument("--baselines", default="random,greedy,drive,plan")
ap.add_argument("--scenario", default=None, help="scenario file for training (its [train] options)")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)

def ev(policy, horizon):
    r = subprocess.run([a.swarm, "eval", "--policy", policy, "--episodes", str(a.episodes), "--horizon", str(horizon), "--json"], check=True, capture_output=True, text=True)
    return json.loads(r.stdout)

rows = []
for b in [x for x in a.baselines.split(",") if x]:
    for T in (100, 300):
        r = ev(b, T); r["policy"] = b; r["train_seed"] = ""; rows.append(r)
        print(f"{b} T={T}: {r['success']:.3f}", file=sys.stderr)
for seed in [s for s in a.seeds.split(",") if s]:
    if a.processes:
        d = os.path.join(a.out, f"train-{a.label.replace(' ', '_')}-{seed}")
        subprocess.run([a.swarm, "train"] + ([a.scenario] if a.scenario else []) + ["--seed", seed, "--out", d, "--no-eval"] + a.train_args.split(), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        q = os.path.join(d, "qnet.json")
    else:
        q = os.path.join(a.out, f"q-{a.label.replace(' ', '_')}-{seed}.json")
        subprocess.run([a.swarm, "train"] + ([a.scenario] if a.scenario else []) + ["--in-process", "--seed", seed, "--out", q, "--no-eval"] + a.train_args.split(), check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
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
    label = n if n != a.label else f"{a.label} ({len(set(r['train_seed'] for r in rs))} training seeds, mean ± sd)"
    print(f"| {label} | {fmt(rs, 100)} | {fmt(rs, 300)} |")
print(f"\nraw numbers: {path}", file=sys.stderr)
