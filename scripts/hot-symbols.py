#!/usr/bin/env python3
"""Writes link/hot-text.ld: a linker script that packs the functions a robot, the world and the
supervisor run every tick, hottest first, into one output section `.text.hot` placed before
`.text` (build.rs passes it to the linker with -T).

Usage: scripts/hot-symbols.py [--swarm PATH] [--robots 1000] [--seconds 4] [--out link/hot-text.ld]

Why: at 1000 robot processes on 2 cores every robot's tick starts cold; after 999 other address
spaces ran, each distinct page it touches is a TLB miss with a page walk through cold page tables,
about 0.1 to 0.2 us each on this VM (see ARCHITECTURE.md, "Code layout"). Left to the linker's
default order, the 50-odd functions of a robot's tick sit on 36 pages of the binary's 1200;
packed, on 10.

How: runs `swarm stress` with --robots robot processes, samples every CPU with `perf record` for
--seconds in the steady state, and keeps the leaf symbols that fell in the swarm binary: the
robots' first, by samples, then the world's, then the rest's. A function too short to be sampled
stays where the linker puts it. Needs perf and the permission to sample the whole system (root,
or kernel.perf_event_paranoid <= 0).

The script names input sections (`.text.<mangled name>`, one per function) by patterns: the
hashes in mangled names (`17h<16 hex>E`, `.llvm.<n>`, v0's crate disambiguators `Cs<..>_`) depend
on the build (its path, the toolchain) and become `*`; a pattern may then also take another
instantiation of the same generic function. A renamed function no longer matches; the test
`hot_functions_are_packed_in_the_binary` then asks for this script to be run again.

Two builds of the same source at two paths (a clone in another folder, as CI's) can inline a few
generic functions of iceoryx2 differently, so that one build has a function the other does not:
`--also BINARY` (repeatable) keeps only the functions that every given build has.
"""
import argparse, fnmatch, collections, os, re, shutil, signal, subprocess, sys, tempfile, time

ap = argparse.ArgumentParser()
ap.add_argument("--swarm", default=os.environ.get("SWARM", "target/release/swarm"))
ap.add_argument("--robots", type=int, default=1000)
ap.add_argument("--also", action="append", default=[],
                help="another build of the same source (a clone at another path inlines some generic functions differently): keep only the functions every build has")
ap.add_argument("--seconds", type=float, default=4.0)
ap.add_argument("--out", default="link/hot-text.ld")
a = ap.parse_args()

if shutil.which("perf") is None:
    sys.exit("hot-symbols: perf is not installed (it samples the running swarm)")
swarm = os.path.abspath(a.swarm)
if not os.path.exists(swarm):
    sys.exit(f"hot-symbols: no swarm binary at {swarm} (build it: cargo build --release)")

tmp = tempfile.mkdtemp(prefix="hot-symbols-")
run_dir = os.path.join(tmp, "run")
cmd = [swarm, "stress", "--leaders", "1", "--followers", str(a.robots - 1), "--ticks", "1000000",
       "--deadline-ms", "5000", "--out", run_dir, "--json", "--no-record"]
run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
trace = os.path.join(run_dir, "trace.jsonl")
try:
    start = time.time()
    while not (os.path.exists(trace) and os.path.getsize(trace) > 0):
        if run.poll() is not None:
            sys.exit(f"hot-symbols: the stress run ended before its first tick (exit {run.returncode})")
        if time.time() - start > 300:
            sys.exit("hot-symbols: no tick within 300 s")
        time.sleep(0.5)
    time.sleep(3)
    # the roles of the processes, from their command lines: `swarm robot ...`, `swarm world ...`
    roles = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                argv = f.read().split(b"\0")
        except OSError:
            continue
        if argv and os.path.basename(argv[0].decode(errors="replace")) == os.path.basename(swarm) and len(argv) > 1:
            roles[pid] = argv[1].decode(errors="replace")
    data = os.path.join(tmp, "perf.data")
    subprocess.run(["perf", "record", "-a", "-o", data, "--", "sleep", str(a.seconds)],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
finally:
    os.killpg(run.pid, signal.SIGINT)
    try:
        run.wait(timeout=120)
    except subprocess.TimeoutExpired:
        os.killpg(run.pid, signal.SIGKILL)
        run.wait()

script = subprocess.run(["perf", "script", "-i", data, "--no-demangle", "-F", "pid,ip,sym,dso"],
                        check=True, capture_output=True, text=True).stdout
shutil.rmtree(tmp, ignore_errors=True)

counts = {"robot": collections.Counter(), "world": collections.Counter(), "other": collections.Counter()}
line_re = re.compile(r"^\s*(\d+)\s+[0-9a-f]+\s+(\S+)\s+\((.*)\)\s*$")
for line in script.splitlines():
    m = line_re.match(line)
    if not m:
        continue
    pid, sym, dso = m.groups()
    if pid not in roles or sym == "[unknown]" or os.path.basename(dso) != os.path.basename(swarm):
        continue
    role = roles[pid] if roles[pid] in ("robot", "world") else "other"
    counts[role][sym] += 1



def pattern(sym):
    """The build-independent part of a mangled name, its hashes as `*`."""
    p = re.sub(r"17h[0-9a-f]{16}E(\.llvm\.\d+)?$", "17h*", sym)
    p = re.sub(r"\.llvm\.\d+$", "*", p)
    return re.sub(r"Cs[0-9A-Za-z]+_", "Cs*_", p) if p.startswith("_R") else p


if sum(counts["robot"].values()) < 1000:
    sys.exit(f"hot-symbols: only {sum(counts['robot'].values())} samples in robot processes; is perf allowed to sample the system?")
def defined(binary):
    out = subprocess.run(["nm", "--defined-only", binary], check=True, capture_output=True, text=True).stdout
    return [l.split()[-1] for l in out.splitlines() if l.strip()]


others = [defined(b) for b in a.also]


def everywhere(p):
    """True when every other build has a function the pattern names."""
    return all(any(fnmatch.fnmatchcase(n, p) for n in names) for names in others)


seen, body = set(), []
for role in ("robot", "world", "other"):
    body.append(f"    /* {role} */")
    for sym, _ in counts[role].most_common():
        p = pattern(sym)
        if p not in seen and everywhere(p):
            seen.add(p)
            body.append(f"    *(.text.{p})")
os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
with open(a.out, "w") as f:
    f.write("/* Written by scripts/hot-symbols.py from a profile of a {}-robot run: the functions of a tick,\n"
            "   a robot's first, hottest first. build.rs gives this script to the linker. */\n".format(a.robots))
    f.write("SECTIONS\n{\n  .text.hot : {\n" + "\n".join(body) + "\n  }\n}\nINSERT BEFORE .text;\n")
print(f"hot-symbols: {len(seen)} patterns ({len(counts['robot'])} functions of the robots', "
      f"{sum(counts['robot'].values())} robot samples) -> {a.out}")
