#!/usr/bin/env bash
# A/B of two swarm binaries (or environments) at N robot processes on a noisy shared host.
#
#   scripts/ab-alternate.sh BIN_A BIN_B [ROUNDS] [SECONDS]     (env: N=1000, ENV_A=, ENV_B=)
#
# Both swarms are started (`swarm stress`, lock-step, recorder off), each in a process session of
# its own (setsid), but only one runs at a time: the other's whole process group is SIGSTOPped.
# Every SECONDS the two swap, ROUNDS times, and the ticks each made in its windows are counted from
# its trace. Back to back runs on this machine differ by up to 2x within minutes (its neighbours);
# windows a few seconds apart see the same host, so the ratio B/A is what the binaries differ by.
# Run it both ways round: B has had a 0 to 3 % edge in A/A runs. Also prints, per side, the busy
# CPU time per tick and the share of the CPUs idle and stolen in its windows (from /proc/stat).
set -euo pipefail
A=${1:?usage: ab-alternate.sh BIN_A BIN_B [ROUNDS] [SECONDS]}; B=${2:?usage: ab-alternate.sh BIN_A BIN_B [ROUNDS] [SECONDS]}
R=${3:-5}; S=${4:-3}; N=${N:-1000}
dir=$(mktemp -d /tmp/ab-alternate.XXXXXX)
pids=()
cleanup() { for p in "${pids[@]}"; do kill -CONT -- "-$p" 2>/dev/null || true; kill -TERM "$p" 2>/dev/null || true; done; rm -rf "$dir"; }
trap cleanup EXIT
start() {  # start BIN ENV NAME: runs a swarm in its own process session, waits for its first tick, stops it
  setsid env $2 "$1" stress --leaders 1 --followers $((N - 1)) --ticks 100000000 --deadline-ms 600000 \
    --out "$dir/$3" --json --no-record >/dev/null 2>&1 &
  local p=$!; pids+=("$p")
  until [ -s "$dir/$3/trace.jsonl" ]; do kill -0 "$p" 2>/dev/null || { echo "swarm $3 ($1) ended before its first tick" >&2; exit 1; }; sleep 0.5; done
  sleep 1; kill -STOP -- "-$p"
}
# A window's ticks are the lines appended to the running swarm's trace: its size before and after,
# then the newlines in between, counted after the window (a 1000-robot trace line is 40 KB: a
# `wc -l` of the whole file inside the window took seconds of CPU from the swarm it measured).
size() { stat -c %s "$dir/$1/trace.jsonl"; }
count() { { tail -c +$(($2 + 1)) "$dir/$1/trace.jsonl" || true; } | head -c $(($3 - $2)) | wc -l; }
cpu() { awk '/^cpu /{print $2+$3+$4+$7+$8, $5+$6, $9}' /proc/stat; }  # busy idle steal, in jiffies
jiffies() { # jiffies SIDE "C0" "C1": adds the window's busy, idle and steal to SIDE's sums
  set -- $1 $2 $3
  local b=$(($5 - $2)) i=$(($6 - $3)) st=$(($7 - $4))
  if [ "$1" = a ]; then ba=$((ba + b)); ia=$((ia + i)); sa=$((sa + st)); else bb=$((bb + b)); ib=$((ib + i)); sb=$((sb + st)); fi
}
start "$A" "${ENV_A:-}" a; start "$B" "${ENV_B:-}" b
ta=0; tb=0; windows=""; ba=0; ia=0; sa=0; bb=0; ib=0; sb=0
for _ in $(seq "$R"); do
  for w in a b; do
    if [ $w = a ]; then p=${pids[0]}; o=b; else p=${pids[1]}; o=a; fi
    kill -CONT -- "-$p"; sleep 0.5
    c0=$(cpu); l0=$(size $w); m0=$(size $o); sleep "$S"; l1=$(size $w); m1=$(size $o); c1=$(cpu)
    kill -STOP -- "-$p"
    [ "$m1" = "$m0" ] || echo "warning: the stopped swarm wrote $((m1 - m0)) bytes of trace" >&2
    n=$(count $w "$l0" "$l1"); windows="$windows $w$n"; jiffies $w "$c0" "$c1"
    if [ $w = a ]; then ta=$((ta + n)); else tb=$((tb + n)); fi
  done
done
for p in "${pids[@]}"; do kill -CONT -- "-$p"; done
sleep 1
for p in "${pids[@]}"; do kill -INT "$p"; done
for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
pids=()
echo "windows (ticks in ${S} s):$windows"
python3 -c "print('A %s: %d ticks   B %s: %d ticks   B/A %.3f' % ('$A', $ta, '$B', $tb, $tb / max($ta, 1)))"
hz=$(getconf CLK_TCK)
python3 -c "
for n, t, b, i, s in (('A', $ta, $ba, $ia, $sa), ('B', $tb, $bb, $ib, $sb)):
    all = max(b + i + s, 1)
    print('%s: busy CPU %.2f ms per tick, idle %.1f %%, stolen %.1f %% of the CPUs' % (n, 1e3 * b / $hz / max(t, 1), 100 * i / all, 100 * s / all))"
