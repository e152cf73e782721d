#!/usr/bin/env python3
"""Scaling benchmark: `swarm stress` with 6, 50, 200 and 1000 robot processes, lock-step.

Usage: scripts/scale-bench.py [--swarm PATH] [--sizes 6,50,200,1000] [--ticks 200] [--out bench-results]
Writes OUT/scale.csv (raw figures of every run) and OUT/scale.png (needs matplotlib).
"""
import argparse, csv, json, os, subprocess, sys, tempfile, shutil

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--sizes", default="6,50,200,1000")
ap.add_argument("--ticks", type=int, default=200)
ap.add_argument("--out", default="bench-results")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)
rows = []
for n in [int(x) for x in a.sizes.split(",")]:
    d = tempfile.mkdtemp(prefix=f"swarm-scale-{n}-")
    run = os.path.join(d, "run")
    r = subprocess.run([a.swarm, "stress", "--leaders", "1", "--followers", str(n - 1), "--ticks", str(a.ticks), "--deadline-ms", "5000", "--out", run, "--json", "--no-record"], capture_output=True, text=True)
    line = [l for l in r.stdout.splitlines() if l.startswith("{")]
    if not line:
        sys.exit(f"stress with {n} robots printed no report:\n{r.stdout}\n{r.stderr}")
    rep = json.loads(line[-1])
    rep["robots"] = n
    rows.append(rep)
    print(f"{n} robots: tick p50 {rep['tick_p50_us']:.0f} us, p99 {rep['tick_p99_us']:.0f} us, {rep['robot_steps_per_s']:.0f} robot-steps/s, PSS {rep['pss_mib']:.2f} MiB, {rep['status']}", file=sys.stderr)
    shutil.rmtree(d, ignore_errors=True)
keys = ["robots", "processes", "ticks", "tick_p50_us", "tick_p99_us", "tick_max_us", "robot_steps_per_s", "rss_mib", "pss_mib", "deadline_misses", "status"]
with open(os.path.join(a.out, "scale.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys); w.writeheader()
    for r in rows: w.writerow({k: r.get(k) for k in keys})
print("| robot processes | tick p50 (us) | tick p99 (us) | p50 per robot (us) | robot-steps/s | RSS / robot (MiB) | PSS / robot (MiB) |")
print("|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['robots']} | {r['tick_p50_us']:.0f} | {r['tick_p99_us']:.0f} | {r['tick_p50_us'] / r['robots']:.1f} | {r['robot_steps_per_s']:.0f} | {r['rss_mib']:.2f} | {r['pss_mib']:.2f} |")
try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit("matplotlib missing: no plot")
ns = [r["robots"] for r in rows]
fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
ax[0].loglog(ns, [r["tick_p50_us"] / 1000 for r in rows], "o-", label="tick p50")
ax[0].loglog(ns, [r["tick_p99_us"] / 1000 for r in rows], "s-", label="tick p99")
base = rows[0]["tick_p50_us"] / 1000 / ns[0]
ax[0].loglog(ns, [base * n for n in ns], "k--", lw=0.8, label="linear from 6 robots")
ax[0].axhline(20, color="r", lw=0.8, ls=":", label="target p99 at 1000: 20 ms")
ax[0].set_xlabel("robot processes"); ax[0].set_ylabel("ms"); ax[0].set_title("lock-step tick latency"); ax[0].legend(fontsize=8)
ax[1].semilogx(ns, [r["pss_mib"] for r in rows], "o-", label="PSS per robot")
ax[1].semilogx(ns, [r["rss_mib"] for r in rows], "s-", label="RSS per robot")
ax[1].axhline(4, color="r", lw=0.8, ls=":", label="target PSS: 4 MiB")
ax[1].set_xlabel("robot processes"); ax[1].set_ylabel("MiB"); ax[1].set_title("memory per robot process"); ax[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(a.out, "scale.png"), dpi=110)
print(f"plot: {os.path.join(a.out, 'scale.png')}", file=sys.stderr)
