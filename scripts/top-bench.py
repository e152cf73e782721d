#!/usr/bin/env python3
"""What a `swarm top` watching a 1000-robot lock-step swarm costs its tick.

Usage: scripts/top-bench.py [--swarm PATH] [--ticks 2000] [--repeats 3] [--robots 1000]
                            [--out bench-results/bench-top.txt]

In one run of this script, `swarm stress --leaders 1 --followers 999 --ticks N --no-record` runs
2 x --repeats times, alternately without and with a `swarm top` attached (the order flips every
repeat, so a drift of this shared machine hits both alike). The top runs in a tmux pane of 160 x
50 (a pseudo-terminal, as a person would run it), started as soon as the run is registered, so
it is subscribed before the first tick and draws the whole run; it ends by itself with the run.
Each run's tick p50/p99 (exchange: state out to the last command, from `stress-report.json`) and
whole tick p50 (`world-stats.json`) are printed, then the medians over the repeats and their
ratio with / without. Also: the top's CPU time (bash `times` of its pane) and the tick it showed
last, to prove it was watching.
"""
import argparse, json, os, shutil, statistics, subprocess, sys, tempfile, time

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--ticks", type=int, default=2000)
ap.add_argument("--repeats", type=int, default=3)
ap.add_argument("--robots", type=int, default=1000)
ap.add_argument("--out", default="bench-results/bench-top.txt")
a = ap.parse_args()
swarm = os.path.abspath(a.swarm)
if not shutil.which("tmux"):
    sys.exit("top-bench: needs tmux")
sock = f"topbench{os.getpid()}"


def tmux(*args):
    return subprocess.run(["tmux", "-L", sock, *args], capture_output=True, text=True)


def shown_tick(screen):
    for line in screen.splitlines():
        rest = line.lstrip("│ ")
        if rest.startswith("tick "):
            try:
                return int(rest.split()[1])
            except (IndexError, ValueError):
                return None
    return None


def one_run(with_top, base):
    out = os.path.join(base, "top" if with_top else "plain")
    registry = os.path.join(base, "registry-" + ("top" if with_top else "plain"))
    env = dict(os.environ, SWARM_RUNS_DIR=registry)
    cmd = [swarm, "stress", "--leaders", "1", "--followers", str(a.robots - 1), "--ticks", str(a.ticks),
           "--no-record", "--out", out, "--json"]
    started = time.time()
    sup = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last_tick, top_cpu, ended = None, None, None
    if with_top:
        while not (os.path.isdir(registry) and any(f.endswith(".json") for f in os.listdir(registry))):
            if sup.poll() is not None:
                sys.exit("top-bench: the swarm ended before it was registered")
            time.sleep(0.05)
        times = os.path.join(base, "top-times.txt")
        shell = f"SWARM_RUNS_DIR='{registry}' '{swarm}' top '{out}'; times > '{times}'; sleep 600"
        r = tmux("new-session", "-d", "-s", "top", "-x", "160", "-y", "50", "bash", "-c", shell)
        if r.returncode != 0:
            sys.exit(f"top-bench: tmux: {r.stderr}")
        while sup.poll() is None:
            t = shown_tick(tmux("capture-pane", "-p", "-t", "top").stdout)
            last_tick = t if t is not None else last_tick
            time.sleep(2)
        deadline = time.time() + 10
        while not os.path.exists(times) and time.time() < deadline:
            time.sleep(0.1)
        screen = tmux("capture-pane", "-p", "-t", "top").stdout
        ended = "has ended" in screen
        tmux("kill-session", "-t", "top")
        if os.path.exists(times):
            # bash `times`: the shell's user and system time, then its children's (the top)
            child = open(times).read().splitlines()[1].split()
            secs = lambda s: float(s.split("m")[0]) * 60 + float(s.split("m")[1].rstrip("s"))
            top_cpu = secs(child[0]) + secs(child[1])
    else:
        sup.wait()
    wall = time.time() - started
    rep = json.load(open(os.path.join(out, "stress-report.json")))
    ws = json.load(open(os.path.join(out, "world-stats.json")))
    row = dict(top="on" if with_top else "off", p50=rep["tick_p50_us"], p99=rep["tick_p99_us"], total_p50=ws["tick_total_us"]["p50"],
               misses=rep["deadline_misses"], ticks=rep["ticks"], status=rep["status"], wall=wall, top_cpu=top_cpu,
               last_tick=last_tick, ended=ended)
    shutil.rmtree(out, ignore_errors=True)
    return row


lines = []
def say(s=""):
    print(s, flush=True)
    lines.append(s)


base = tempfile.mkdtemp(prefix="top-bench-")
rows = []
try:
    say(f"swarm top attached or not: {a.repeats} x (off, on), alternating order; `swarm stress --leaders 1 --followers {a.robots - 1} "
        f"--ticks {a.ticks} --no-record`, lock-step; top in a tmux pane 160 x 50 ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})")
    say()
    say("| run | top | tick p50 (us) | tick p99 (us) | whole tick p50 (us) | deadline misses | ticks | status | wall (s) | top CPU (s) | tick top showed last | top said the run ended |")
    say("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for i in range(a.repeats):
        for with_top in ([False, True] if i % 2 == 0 else [True, False]):
            r = one_run(with_top, base)
            rows.append(r)
            fmt = lambda v, f="{:.1f}": "-" if v is None else f.format(v)
            say(f"| {i} | {r['top']} | {r['p50']:.1f} | {r['p99']:.1f} | {r['total_p50']:.1f} | {r['misses']} | {r['ticks']} | {r['status']} | "
                f"{r['wall']:.1f} | {fmt(r['top_cpu'], '{:.2f}')} | {fmt(r['last_tick'], '{}')} | {fmt(r['ended'], '{}')} |")
    say()
    for key, name in [("p50", "tick p50"), ("p99", "tick p99"), ("total_p50", "whole tick p50")]:
        off = statistics.median(r[key] for r in rows if r["top"] == "off")
        on = statistics.median(r[key] for r in rows if r["top"] == "on")
        say(f"{name}, median of runs: without top {off:.1f} us, with top {on:.1f} us: with/without = {on / off:.3f}")
    # each repeat's pair ran back to back: their ratio sees one state of this shared machine
    for key, name in [("p50", "tick p50"), ("p99", "tick p99")]:
        pairs = []
        for i in range(a.repeats):
            pair = {r["top"]: r[key] for r in rows[2 * i:2 * i + 2]}
            pairs.append(pair["on"] / pair["off"])
        say(f"{name}, with/without per repeat: {', '.join(f'{p:.3f}' for p in pairs)}; median {statistics.median(pairs):.3f}")
    cpus = [r["top_cpu"] for r in rows if r["top_cpu"] is not None]
    if cpus:
        say(f"top's CPU time per run: median {statistics.median(cpus):.2f} s over a median wall time of "
            f"{statistics.median(r['wall'] for r in rows if r['top'] == 'on'):.1f} s (the start-up of the {a.robots} robots included)")
    say(f"command: scripts/top-bench.py --ticks {a.ticks} --repeats {a.repeats} --robots {a.robots}")
finally:
    tmux("kill-server")
    shutil.rmtree(base, ignore_errors=True)
os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
with open(a.out, "w") as f:
    f.write("\n".join(lines) + "\n")
