#!/usr/bin/env python3
"""Scaling benchmark: `swarm stress` with 6, 50, 200 and 1000 robot processes, lock-step.

Usage: scripts/scale-bench.py [--swarm PATH] [--sizes 6,50,200,1000] [--ticks 1000] [--repeat 3]
                              [--baseline PATH] [--out bench-results]

Each size runs --repeat times (the table shows the median run by tick p50; this shared machine
varies by tens of percent between runs). With --baseline, every run of --swarm is followed by a
run of the baseline binary at the same size, and the table gets the ratio of the two medians:
both measured in the same run of this script, interleaved, so the machine's mood hits both alike.

"tick" is the exchange: from the world publishing a state to the last robot's command (what
`swarm stress` reports as tick_p50_us); "full tick" adds the world's physics step and trace (with
collisions on, rapier's ten substeps of every disc, which dominate at 50 and 200 robots). Every
run also gets the CPU time of its steady state (10 % to 90 % of its ticks): busy, idle and stolen
CPU-milliseconds per tick; the busy time is the figure the hypervisor's steal distorts least.

Writes OUT/NAME.csv (every run), OUT/NAME.png (needs matplotlib) and prints a markdown table.
"""
import argparse, csv, json, os, subprocess, sys, tempfile, shutil, time

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--baseline", default=None, help="another swarm binary to interleave with --swarm")
ap.add_argument("--sizes", default="6,50,200,1000")
ap.add_argument("--ticks", type=int, default=1000, help="ticks at 1000 robots; smaller swarms run proportionally more (at most 20000)")
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--out", default="bench-results")
ap.add_argument("--name", default="scale", help="file names OUT/NAME.csv, OUT/NAME.png")
a = ap.parse_args()
os.makedirs(a.out, exist_ok=True)


def ticks_for(n):
    """About the same wall time for every size: a 6-robot tick is 35 us, a burst of noise on this
    shared machine would be a tenth of a short run."""
    return max(a.ticks, min(20000, a.ticks * 1000 // n))


def cpu_times():
    """Jiffies of all CPUs from /proc/stat: (busy, idle, steal, total)."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    user, nice, system, idle, iowait, irq, softirq, steal = v[:8]
    return user + nice + system + irq + softirq, idle + iowait, steal, sum(v[:8])


class TraceCounter:
    """Counts the lines of a run's trace.jsonl as it grows, reading only the bytes added since
    the last look: one line per tick, as `swarm stress` without a scenario runs one arena."""

    def __init__(self, path):
        self.path, self.pos, self.lines = path, 0, 0

    def poll(self):
        try:
            with open(self.path, "rb") as f:
                f.seek(self.pos)
                chunk = f.read()
        except FileNotFoundError:
            return 0
        self.pos += len(chunk)
        self.lines += chunk.count(b"\n")
        return self.lines


def stress(binary, n):
    """One run; besides its report, the CPU time of its steady state: /proc/stat is read when
    10 % and when 90 % of the ticks are in the trace, so start-up and shutdown stay out, and the
    busy, idle and stolen CPU-milliseconds per tick come out apart."""
    d = tempfile.mkdtemp(prefix=f"swarm-scale-{n}-")
    ticks = ticks_for(n)
    _, _, steal0, total0 = cpu_times()
    run = os.path.join(d, "run")
    # output to files, not pipes: a pipe nobody reads until the end could fill and stall the run
    out_f, err_f = open(os.path.join(d, "stdout"), "w+"), open(os.path.join(d, "stderr"), "w+")
    p = subprocess.Popen([binary, "stress", "--leaders", "1", "--followers", str(n - 1), "--ticks", str(ticks), "--deadline-ms", "5000",
                          "--out", run, "--json", "--no-record"], stdout=out_f, stderr=err_f, text=True)
    trace, window = TraceCounter(os.path.join(run, "trace.jsonl")), []
    for mark in (ticks // 10, ticks * 9 // 10):
        while p.poll() is None and trace.poll() < mark:
            time.sleep(0.02)
        if p.poll() is None:
            window.append((trace.lines, cpu_times()))
    p.wait()
    out_f.seek(0), err_f.seek(0)
    out, err = out_f.read(), err_f.read()
    out_f.close(), err_f.close()
    line = [l for l in out.splitlines() if l.startswith("{")]
    if not line:
        sys.exit(f"stress with {n} robots ({binary}) printed no report:\n{out}\n{err}")
    rep = json.loads(line[-1])
    with open(os.path.join(run, "summary.json")) as f:
        s = json.load(f)
    rep["wall_s"] = s["wall_s"]
    rep["tick_total_p50_us"] = s["tick_total_us"]["p50"]
    rep["robots"] = n
    # the hypervisor's share of this machine's CPUs during the run: the noise made visible
    _, _, steal1, total1 = cpu_times()
    rep["steal_pct"] = 100.0 * (steal1 - steal0) / max(1, total1 - total0)
    if len(window) == 2 and window[1][0] > window[0][0]:
        dt = window[1][0] - window[0][0]
        jiffy_ms = 1000.0 / os.sysconf("SC_CLK_TCK")
        busy, idle, steal = (jiffy_ms * (b - a) / dt for a, b in zip(window[0][1][:3], window[1][1][:3]))
        rep.update(window_ticks=dt, busy_ms_per_tick=busy, idle_ms_per_tick=idle, steal_ms_per_tick=steal)
    shutil.rmtree(d, ignore_errors=True)
    return rep


def median_run(runs):
    """The run whose tick p50 is the median (a real run, so its p99 and memory belong to it)."""
    runs = sorted(runs, key=lambda r: r["tick_p50_us"])
    return runs[(len(runs) - 1) // 2]


binaries = [("swarm", a.swarm)] + ([("baseline", a.baseline)] if a.baseline else [])
rows = []
for n in [int(x) for x in a.sizes.split(",")]:
    for k in range(a.repeat):
        for label, binary in binaries:
            rep = stress(binary, n)
            rep["binary"] = label
            rep["repeat"] = k
            rows.append(rep)
            print(f"{n} robots, {label} #{k}: tick p50 {rep['tick_p50_us']:.0f} us, p99 {rep['tick_p99_us']:.0f} us, "
                  f"{rep['robot_steps_per_s']:.0f} robot-steps/s, PSS {rep['pss_mib']:.2f} MiB, wall {rep['wall_s']:.0f} s, steal {rep['steal_pct']:.1f} %, "
                  f"CPU per tick busy {rep.get('busy_ms_per_tick', float('nan')):.2f} / idle {rep.get('idle_ms_per_tick', float('nan')):.2f} / stolen {rep.get('steal_ms_per_tick', float('nan')):.2f} ms, {rep['status']}",
                  file=sys.stderr)
keys = ["robots", "binary", "repeat", "processes", "ticks", "tick_p50_us", "tick_p99_us", "tick_max_us", "tick_total_p50_us",
        "robot_steps_per_s", "rss_mib", "pss_mib", "deadline_misses", "wall_s", "steal_pct", "window_ticks", "busy_ms_per_tick", "idle_ms_per_tick",
        "steal_ms_per_tick", "status"]
with open(os.path.join(a.out, f"{a.name}.csv"), "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: r.get(k) for k in keys})

sizes = sorted({r["robots"] for r in rows})
med = {(n, b): median_run([r for r in rows if r["robots"] == n and r["binary"] == b]) for n in sizes for b, _ in binaries}
head = "| robot processes | ticks | tick p50 (us) | tick p99 (us) | full tick p50 (us) | p50 per robot (us) | robot-steps/s | RSS / robot (MiB) | PSS / robot (MiB) | start + stop (s) | CPU stolen (%) | busy CPU per robot-tick (us) |"
sep = "|---|---|---|---|---|---|---|---|---|---|---|---|"
if a.baseline:
    head += " baseline p50 / p99 (us) | p50 ratio | baseline start + stop (s) |"
    sep += "---|---|---|"
print(head)
print(sep)
for n in sizes:
    r = med[(n, "swarm")]
    # wall time minus the ticks: starting and stopping the processes (estimated with the median
    # tick, so a short run of a small swarm can come out below zero: shown as 0)
    overhead = max(0.0, r["wall_s"] - r["tick_total_p50_us"] * r["ticks"] / 1e6)
    line = (f"| {n} | {r['ticks']} | {r['tick_p50_us']:.0f} | {r['tick_p99_us']:.0f} | {r['tick_total_p50_us']:.0f} | {r['tick_p50_us'] / n:.1f} | {r['robot_steps_per_s']:.0f} | "
            f"{r['rss_mib']:.2f} | {r['pss_mib']:.2f} | {overhead:.0f} | {r['steal_pct']:.1f} | {1000 * r.get('busy_ms_per_tick', float('nan')) / n:.1f} |")
    if a.baseline:
        b = med[(n, "baseline")]
        bover = max(0.0, b["wall_s"] - b["tick_total_p50_us"] * b["ticks"] / 1e6)
        line += f" {b['tick_p50_us']:.0f} / {b['tick_p99_us']:.0f} | {r['tick_p50_us'] / b['tick_p50_us']:.2f} | {bover:.0f} |"
    print(line)
try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    sys.exit("matplotlib missing: no plot")
fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
for label, style in [("swarm", "-"), ("baseline", "--")]:
    if (sizes[0], label) not in med:
        continue
    ms = [med[(n, label)] for n in sizes]
    name = "" if label == "swarm" else " (baseline)"
    ax[0].loglog(sizes, [r["tick_p50_us"] / 1000 for r in ms], "o" + style, label="tick p50" + name)
    ax[0].loglog(sizes, [r["tick_p99_us"] / 1000 for r in ms], "s" + style, label="tick p99" + name)
ms = [med[(n, "swarm")] for n in sizes]
base = ms[0]["tick_p50_us"] / 1000 / sizes[0]
ax[0].loglog(sizes, [base * n for n in sizes], "k:", lw=0.8, label=f"linear from {sizes[0]} robots")
ax[0].axhline(20, color="r", lw=0.8, ls=":", label="target p99 at 1000: 20 ms")
ax[0].set_xlabel("robot processes"); ax[0].set_ylabel("ms"); ax[0].set_title(f"lock-step tick latency (median of {a.repeat} runs)")
ax[0].legend(fontsize=7)
ax[1].semilogx(sizes, [r["pss_mib"] for r in ms], "o-", label="PSS per robot")
ax[1].semilogx(sizes, [r["rss_mib"] for r in ms], "s-", label="RSS per robot")
ax[1].axhline(4, color="r", lw=0.8, ls=":", label="target PSS: 4 MiB")
ax[1].set_xlabel("robot processes"); ax[1].set_ylabel("MiB"); ax[1].set_title("memory per robot process"); ax[1].legend(fontsize=8)
fig.tight_layout()
fig.savefig(os.path.join(a.out, f"{a.name}.png"), dpi=110)
print(f"plot: {os.path.join(a.out, a.name + '.png')}", file=sys.stderr)
