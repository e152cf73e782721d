#!/usr/bin/env python3
"""Herding to any point: held-out success of policies at the anchors of the measurement set, in
the world of `scenarios/anchors/anywhere.toml` (the leader starts behind the flock from the
anchor, the followers in the middle of the arena; rapier discs that collide, the embedded
default's `run.engine`, or with `--engine ideal` the point world), each anchor fixed with `swarm eval --anchor`.

The anchors: the four corners, the four wall midpoints, the centre, and 20 anchors drawn
uniformly at least 0.3 m from the walls (Python's random.Random(29), so every run has the same).
Each (policy, anchor) is evaluated at horizon 100 and at 300 on the same held-out episodes.

Usage: scripts/anchors-anywhere.py --policy P [--policy P2 ...] [--episodes 1000] [--horizons 100,300]
       [--swarm PATH] [--scenario scenarios/anchors/anywhere.toml] [--only corner,mid,centre,uniform]
       [--at X,Y ...] [--engine ideal] [--csv bench-results/anchors-anywhere.csv]
       scripts/anchors-anywhere.py --table FILE.csv [FILE2.csv ...] [--plot POLICY --png OUT.png]
Appends to the CSV (skipping what it already holds, so that a run cut off goes on) (policy, anchor, kind, success at each horizon with its 95 % Wilson interval,
episodes, seconds per decision), so that runs side by side (one per policy) each write their
own; `--table` prints the Markdown tables of the CSVs together: per anchor, and per kind of
anchor the mean and the worst; with --plot, a map of the arena with POLICY's success@300 at each
anchor (needs matplotlib).
"""
import argparse, csv, json, os, random, subprocess, sys, time

from arena_plot import anchor_map

W, H, MARGIN = 3.0, 2.0, 0.3


def anchors():
    out = [("corner", x, y) for x, y in [(0.0, 0.0), (W, 0.0), (0.0, H), (W, H)]]
    out += [("mid", x, y) for x, y in [(W / 2, 0.0), (W / 2, H), (0.0, H / 2), (W, H / 2)]]
    out.append(("centre", W / 2, H / 2))
    rng = random.Random(29)
    out += [("uniform", round(rng.uniform(MARGIN, W - MARGIN), 3), round(rng.uniform(MARGIN, H - MARGIN), 3)) for _ in range(20)]
    return out


def evaluate(a, policy, x, y, horizon):
    cmd = [a.swarm, "eval", a.scenario, "--policy", policy, "--anchor", f"{x},{y}", "--episodes", str(a.episodes),
           "--horizon", str(horizon), "--json"] + (["--engine", a.engine] if a.engine else [])
    t0 = time.time()
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"anchors-anywhere: {' '.join(cmd)} failed: {r.stderr.strip()}")
    return json.loads(r.stdout.strip().splitlines()[-1]), time.time() - t0


def run(a):
    kinds = set(a.only.split(","))
    done = set()
    if os.path.exists(a.csv):
        with open(a.csv) as f:
            done = {(r["policy"], float(r["x"]), float(r["y"])) for r in csv.DictReader(f)}
    for policy in a.policy:
        for kind, x, y in anchors():
            if kind not in kinds or (policy, float(x), float(y)) in done or (a.at and (float(x), float(y)) not in a.at):
                continue
            row = {"policy": policy, "kind": kind, "x": x, "y": y, "episodes": a.episodes}
            secs, ticks = 0.0, 0
            for t in (100, 300):
                if t not in a.horizons:
                    row.update({f"success{t}": "", f"low{t}": "", f"high{t}": ""})
                    continue
                e, s = evaluate(a, policy, x, y, t)
                secs, ticks = secs + s, ticks + a.episodes * t
                row.update({f"success{t}": e["success"], f"low{t}": e["success_low"], f"high{t}": e["success_high"]})
            row["s_per_decision"] = f"{secs / ticks:.2e}"
            print(f"{policy} {kind} ({x}, {y}): @100 {row['success100']} @300 {row['success300']}", file=sys.stderr)
            os.makedirs(os.path.dirname(a.csv) or ".", exist_ok=True)
            new = not os.path.exists(a.csv)
            with open(a.csv, "a", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(row))
                if new:
                    w.writeheader()
                w.writerow(row)


def policy_name(p):
    """A column's name: the Q-file's name without its folder, keeping a `lookahead:` form's prefix."""
    head, sep, path = p.rpartition(":") if p.startswith("lookahead:") else ("", "", p)
    return (head + sep).replace("lookahead:5:", "lookahead:") + os.path.basename(path).removesuffix(".json")


def cell(v):
    return "-" if v == "" else f"{float(v):.3f}"


def table(files):
    rows = []
    for path in files:
        with open(path) as f:
            rows += list(csv.DictReader(f))
    policies = list(dict.fromkeys(r["policy"] for r in rows))
    points = list(dict.fromkeys((r["kind"], r["x"], r["y"]) for r in rows))
    at = {(r["policy"], r["kind"], r["x"], r["y"]): r for r in rows}
    name = policy_name
    print("| anchor | " + " | ".join(name(p) for p in policies) + " |")
    print("|---|" + "---|" * len(policies))
    for kind, x, y in points:
        cells = []
        for p in policies:
            r = at.get((p, kind, x, y))
            cells.append("" if r is None else f"{cell(r['success100'])} / {cell(r['success300'])}")
        print(f"| {kind} ({float(x):g}, {float(y):g}) | " + " | ".join(cells) + " |")
    print()
    print("Per kind, the mean over its anchors of success@100 / success@300, and the worst anchor's @300:")
    print()
    print("| kind | " + " | ".join(name(p) for p in policies) + " |")
    print("|---|" + "---|" * len(policies))
    for kind in dict.fromkeys(k for k, _, _ in points):
        cells = []
        for p in policies:
            rs = [at[(p, k, x, y)] for k, x, y in points if k == kind and (p, k, x, y) in at]
            if not rs:
                cells.append("")
                continue
            mean = lambda k: cell(sum(float(r[k]) for r in rs) / len(rs)) if all(r[k] != "" for r in rs) else "-"
            worst = min((float(r["success300"]) for r in rs if r["success300"] != ""), default=None)
            cells.append(f"{mean('success100')} / {mean('success300')}" + ("" if worst is None else f" (worst {worst:.3f})"))
        print(f"| {kind} | " + " | ".join(cells) + " |")
    bound = {(k, x, y): at[("search", k, x, y)] for k, x, y in points if ("search", k, x, y) in at}
    if bound:
        print()
        print("Anchors meeting the goal (success@300 >= 0.9 x the bound's and >= 0.95 where the bound reaches")
        print("0.95; at the corners also success@100 >= 0.98), of those the bound was measured at:")
        print()
        print("| | " + " | ".join(name(p) for p in policies if p != "search") + " |")
        print("|---|" + "---|" * (len(policies) - 1))
        cells = []
        for p in policies:
            if p == "search":
                continue
            met = [meets(at[(p, *k)], b) for k, b in bound.items() if (p, *k) in at]
            cells.append(f"{sum(met)} of {len(met)}")
        print("| meeting the goal | " + " | ".join(cells) + " |")


def meets300(s, bs):
    """True when success@300 `s` meets the goal against the bound's `bs` there."""
    return s >= 0.9 * bs and (bs < 0.95 or s >= 0.95)


def meets(r, b):
    """True when row `r` meets the goal at its anchor against the bound's row `b`."""
    ok = meets300(float(r["success300"]), float(b["success300"]))
    if r["kind"] == "corner":
        ok = ok and r["success100"] != "" and float(r["success100"]) >= 0.98
    return ok


def plot(files, policy, png):
    rows = []
    for path in files:
        with open(path) as f:
            rows += [r for r in csv.DictReader(f) if r["policy"] == policy and r["success300"] != ""]
    if not rows:
        sys.exit(f"anchors-anywhere: no success@300 of {policy} in {files}")
    n = sorted({int(r["episodes"]) for r in rows})
    episodes = f"{n[0]}" if len(n) == 1 else f"{n[0]}-{n[-1]}"
    marks = [(float(r["x"]), float(r["y"]), float(r["success300"])) for r in rows]
    anchor_map(png, f"success@300 of {policy_name(policy)} ({episodes} held-out episodes an anchor)",
               "success@300", W, H, marks, margin=0.2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--policy", action="append", default=[])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
    ap.add_argument("--scenario", default="scenarios/anchors/anywhere.toml")
    ap.add_argument("--only", default="corner,mid,centre,uniform")
    ap.add_argument("--at", action="append", default=[], help="X,Y: only this anchor of the set (repeatable)")
    ap.add_argument("--horizons", default="100,300", help="100, 300 or both")
    ap.add_argument("--engine", choices=["ideal"], help="ideal: the point world instead of the scenario's run.engine")
    ap.add_argument("--csv", default="bench-results/anchors-anywhere.csv")
    ap.add_argument("--table", nargs="+", metavar="CSV")
    ap.add_argument("--plot", help="with --table: the policy whose success@300 is drawn over the arena")
    ap.add_argument("--png", help="with --plot: the image written")
    a = ap.parse_args()
    try:
        a.horizons = {int(t) for t in a.horizons.split(",")}
    except ValueError:
        sys.exit(f"anchors-anywhere: --horizons {a.horizons}: expected 100, 300 or 100,300")
    try:
        a.at = {tuple(float(v) for v in xy.split(",")) for xy in a.at}
    except ValueError:
        sys.exit(f"anchors-anywhere: --at {a.at}: expected X,Y")
    known = {(x, y) for _, x, y in anchors()}
    if any(len(xy) != 2 or xy not in known for xy in a.at):
        sys.exit(f"anchors-anywhere: --at {sorted(a.at)}: every X,Y must be an anchor of the set (see the module doc)")
    if a.episodes < 1 or not a.horizons or not a.horizons <= {100, 300}:
        sys.exit("anchors-anywhere: --episodes must be at least 1 and --horizons 100, 300 or both")
    if a.table:
        table(a.table)
        if a.plot:
            plot(a.table, a.plot, a.png or "anchors-anywhere.png")
    elif not a.policy:
        sys.exit("anchors-anywhere: give --policy (one or more) or --table")
    else:
        run(a)


if __name__ == "__main__":
    main()
