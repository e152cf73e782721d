#!/usr/bin/env python3
"""Leaders that herd together, each from its own view: trains the team network of
scenarios/leaders-<n>.toml for every team size and training seed, evaluates it on the held-out
protocol (1000 episodes of the evaluation stream, ideal model, T = 100 and 300) with every leader
on its own view, runs the same networks with one leader fewer and one more than they were
trained with (scenarios/leaders-<n-1>.toml and leaders-<n+1>.toml, five followers per leader),
and the baselines on the same episodes.

Usage: scripts/leaders-table.py [--sizes 2,3,4] [--seeds 0,1,2] [--train-toml TOML]
                                [--out bench-results] [--models models] [--jobs 1] [--bin PATH]
Uses the `team_eval` example of the agents crate (build it first:
`cargo build --release -p agents --example team_eval`). Kept networks go to
MODELS/leaders-<n>-seed<s>.json and are not trained again when present (delete them to retrain);
the raw output of every training and evaluation is cached in OUT/leaders/. Writes
OUT/leaders-table.csv (every number) and OUT/leaders-table.md (the tables).
"""
import argparse, concurrent.futures as cf, csv, json, os, statistics, subprocess, sys

ap = argparse.ArgumentParser()
ap.add_argument("--sizes", default="2,3,4")
ap.add_argument("--seeds", default="0,1,2")
ap.add_argument("--train-toml", default="", help="body of a [train] table on top of the scenario's")
ap.add_argument("--out", default="bench-results")
ap.add_argument("--models", default="models")
ap.add_argument("--jobs", type=int, default=1, help="evaluations run at once (trainings always one at a time)")
ap.add_argument("--baselines", default="drive,split,greedy,greedy-view,drive-view")
ap.add_argument("--bin", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "release/examples/team_eval"))
ap.add_argument("--variant", action="append", default=[], metavar="NAME=TOML",
                help="instead of the tables: train this variant (a [train] body on top of the scenario's) for every size and seed "
                     "and write OUT/leaders-variants.md (one row per variant, size and seed; repeatable)")
a = ap.parse_args()
cache = os.path.join(a.out, "leaders")
os.makedirs(cache, exist_ok=True)
os.makedirs(a.models, exist_ok=True)
sizes = [int(x) for x in a.sizes.split(",") if x]
seeds = [s for s in a.seeds.split(",") if s]
HORIZONS = (100, 300)

def scenario(n):
    return f"scenarios/leaders-{n}.toml"

def cached(name, argv, env=None):
    path = os.path.join(cache, name)
    if not os.path.exists(path):
        r = subprocess.run(argv, check=True, capture_output=True, text=True, env=env)
        with open(path, "w") as f:
            f.write(r.stdout)
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]

def train(n, seed):
    model = os.path.join(a.models, f"leaders-{n}-seed{seed}.json")
    name = f"train-{n}-{seed}.json"
    if not os.path.exists(model) and os.path.exists(os.path.join(cache, name)):
        os.remove(os.path.join(cache, name))
    env = dict(os.environ, TEAM_EVAL_SAVE=model)
    d = cached(name, [a.bin, "train", scenario(n), seed, a.train_toml], env)[0]
    print(f"trained {n} leaders seed {seed}: {d['selected_T100']['success']:.3f} @100 in {d['train_s']:.0f} s", file=sys.stderr)
    return model, d

def evaluate(n, policy, tag):
    if not os.path.exists(scenario(n)):
        return []
    return cached(f"eval-{n}-{tag}.json", [a.bin, "eval", scenario(n), policy] + [str(t) for t in HORIZONS])

rows = []
def add(size, policy, seed, run_on, r):
    rows.append({"trained_leaders": size, "policy": policy, "train_seed": seed, "run_leaders": run_on, "horizon": r["horizon"],
                 "episodes": r["episodes"], "success": r["success"], "success_low": r["success_low"], "success_high": r["success_high"],
                 "chi": r["chi"], "j_ratio": r["j_ratio"], "median_first_success": r["median_first_success"], "ever_success": r["ever_success"]})

if a.variant:
    lines = ["| variant | leaders | seed | kept @100 | kept @300 | last @100 | last @300 | kept at episode | train s |", "|---|---|---|---|---|---|---|---|---|"]
    for v in a.variant:
        name, body = v.split("=", 1)
        for n in sizes:
            got = []
            for s in seeds:
                d = cached(f"variant-{name}-{n}-{s}.json", [a.bin, "train", scenario(n), s, body])[0]
                got.append((s, d))
                kept = (d.get("best") or {}).get("episodes", "-")
                lines.append(f"| {name} | {n} | {s} | {d['selected_T100']['success']:.3f} | {d['selected_T300']['success']:.3f} | "
                             f"{d['last_T100']['success']:.3f} | {d['last_T300']['success']:.3f} | {kept} | {d['train_s']:.0f} |")
            w = min(got, key=lambda sd: sd[1]["selected_T100"]["success"])
            lines.append(f"| {name} | {n} | **worst (seed {w[0]})** | **{w[1]['selected_T100']['success']:.3f}** | {w[1]['selected_T300']['success']:.3f} | | | | |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(a.out, "leaders-variants.md"), "w") as f:
        f.write(text)
    print(text)
    sys.exit(0)

trainings = {}
for n in sizes:
    for s in seeds:
        trainings[(n, s)] = train(n, s)

jobs = []
around = list(range(max(1, min(sizes) - 1), max(sizes) + 2))
for n in around:
    for b in [x for x in a.baselines.split(",") if x]:
        jobs.append((n, "", n, b, b))
for n in sizes:
    for s in seeds:
        model = trainings[(n, s)][0]
        for m in (n - 1, n + 1):
            if m >= 1:
                jobs.append((n, s, m, model, f"leaders-{n}-seed{s}"))
with cf.ThreadPoolExecutor(a.jobs) as ex:
    results = list(ex.map(lambda j: (j, evaluate(j[2], j[3], j[4])), jobs))
for n in sizes:
    for s in seeds:
        d = trainings[(n, s)][1]
        for T in HORIZONS:
            add(n, "learned", s, n, d[f"selected_T{T}"])
            add(n, "learned (last)", s, n, d[f"last_T{T}"])
for (n, s, m, policy, tag), rs in results:
    for r in rs:
        add(n, "learned" if s != "" else policy, s, m, r)

keys = list(rows[0].keys())
with open(os.path.join(a.out, "leaders-table.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    w.writerows(rows)

def find(**kw):
    return [r for r in rows if all(r[k] == v for k, v in kw.items())]

def cell(r):
    if r is None:
        return "-"
    first = "-" if r["median_first_success"] is None else f"{r['median_first_success']:.0f}"
    return f"{r['success']:.3f} [{r['success_low']:.3f}, {r['success_high']:.3f}] | {r['chi']:.3f} | {r['j_ratio']:.3f} | {first}"

def one(**kw):
    r = find(**kw)
    return r[0] if r else None

out = []
out.append("Leaders herding together, each deciding from its own view (the followers and the other leaders within delta).")
out.append(f"Held-out protocol: 1000 episodes of the evaluation stream (seed 0), ideal model; seeds {', '.join(seeds)}. "
           "success@T [95% Wilson interval] | chi(T) | J(T)/J(0) | median first tick with every follower in.")
out.append("")
labels = {"drive": "drive (each leader drives the whole flock, full sight)", "split": "split (the flock split by angle around the anchor, each leader drives its share, full sight)",
          "greedy": "greedy (one-step, known model, full sight)", "greedy-view": "greedy on each leader's view", "drive-view": "drive on each leader's view"}
for n in sizes:
    out.append(f"### {n} leaders, {5 * n} followers (`{scenario(n)}`)")
    out.append("")
    out.append("| policy | success@100 [95% CI] | chi(100) | J(100)/J(0) | first | success@300 [95% CI] | chi(300) | J(300)/J(0) | first |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    for b in [x for x in a.baselines.split(",") if x]:
        out.append(f"| {labels.get(b, b)} | {cell(one(trained_leaders=n, policy=b, run_leaders=n, horizon=100))} | {cell(one(trained_leaders=n, policy=b, run_leaders=n, horizon=300))} |")
    for s in seeds:
        out.append(f"| learned, training seed {s} | {cell(one(trained_leaders=n, policy='learned', train_seed=s, run_leaders=n, horizon=100))} | {cell(one(trained_leaders=n, policy='learned', train_seed=s, run_leaders=n, horizon=300))} |")
    learned = {T: [one(trained_leaders=n, policy="learned", train_seed=s, run_leaders=n, horizon=T) for s in seeds] for T in HORIZONS}
    if len(seeds) > 1:
        ms = []
        for T in HORIZONS:
            v = [r["success"] for r in learned[T]]
            c = [r["chi"] for r in learned[T]]
            j = [r["j_ratio"] for r in learned[T]]
            ms.append(f"{statistics.mean(v):.3f} ± {statistics.stdev(v):.3f} | {statistics.mean(c):.3f} | {statistics.mean(j):.3f} | -")
        out.append(f"| learned, mean ± sd of {len(seeds)} seeds | {ms[0]} | {ms[1]} |")
    worst = min(seeds, key=lambda s: (one(trained_leaders=n, policy="learned", train_seed=s, run_leaders=n, horizon=100)["success"], s))
    out.append(f"| **learned, worst seed ({worst})** | {cell(one(trained_leaders=n, policy='learned', train_seed=worst, run_leaders=n, horizon=100))} | {cell(one(trained_leaders=n, policy='learned', train_seed=worst, run_leaders=n, horizon=300))} |")
    out.append("")
    times = [trainings[(n, s)][1]["train_s"] for s in seeds]
    kept = [str((trainings[(n, s)][1].get("best") or {}).get("episodes", "-")) for s in seeds]
    last = [f"{one(trained_leaders=n, policy='learned (last)', train_seed=s, run_leaders=n, horizon=100)['success']:.3f}" for s in seeds]
    out.append(f"Training in process, seeds {', '.join(seeds)}: {', '.join(f'{t:.0f}' for t in times)} s; network kept at episode {', '.join(kept)}; "
               f"the last online network @100: {', '.join(last)}.")
    out.append("")

out.append("### The same networks with one leader fewer and one more (five followers per leader)")
out.append("")
out.append("success@100 / success@300 of each kept network on the scenario of the team size it is run with.")
out.append("")
out.append("| trained with | seed | " + " | ".join(f"run with {m}" for m in range(max(1, min(sizes) - 1), max(sizes) + 2)) + " |")
out.append("|---|---|" + "---|" * (max(sizes) + 2 - max(1, min(sizes) - 1)) + "")
for n in sizes:
    for s in seeds:
        cells = []
        for m in range(max(1, min(sizes) - 1), max(sizes) + 2):
            r1 = one(trained_leaders=n, policy="learned", train_seed=s, run_leaders=m, horizon=100)
            r3 = one(trained_leaders=n, policy="learned", train_seed=s, run_leaders=m, horizon=300)
            cells.append(f"{r1['success']:.3f} / {r3['success']:.3f}" if r1 and r3 else "")
        out.append(f"| {n} | {s} | " + " | ".join(cells) + " |")
out.append("")
out.append("Baselines on the same scenarios (success@100 / success@300; the team sizes on either side have the followers of five per leader too):")
out.append("")
out.append("| policy | " + " | ".join(f"L = {m}" for m in around) + " |")
out.append("|---|" + "---|" * len(around))
for b in [x for x in a.baselines.split(",") if x]:
    cs = []
    for m in around:
        r1, r3 = one(trained_leaders=m, policy=b, run_leaders=m, horizon=100), one(trained_leaders=m, policy=b, run_leaders=m, horizon=300)
        cs.append(f"{r1['success']:.3f} / {r3['success']:.3f}" if r1 and r3 else "")
    out.append(f"| {b} | " + " | ".join(cs) + " |")
text = "\n".join(out) + "\n"
with open(os.path.join(a.out, "leaders-table.md"), "w") as f:
    f.write(text)
print(text)
