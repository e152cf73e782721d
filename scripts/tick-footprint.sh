#!/usr/bin/env bash
# The memory a robot touches in one tick, per mapping, at N robot processes (no timing involved,
# so the host's noise does not enter):
#
#   scripts/tick-footprint.sh [BIN]      (env: N=1000, ROBOT=N/2)
#
# Clears the accessed bits of one robot's pages (/proc/PID/clear_refs), lets ~15 ms (one or two
# ticks) pass and reads smaps' Referenced per mapping; then the same with the robot stopped. The
# stopped figures are what other processes make look referenced (pages of shared libraries; the
# kernel's DAMON), so only mappings at zero when stopped count. Needs root (clear_refs).
# At 1000 robots every distinct page a tick touches is a TLB miss with a walk through cold page
# tables: see ARCHITECTURE.md, "Code layout".
set -euo pipefail
BIN=${1:-target/release/swarm}; N=${N:-1000}; ROBOT=${ROBOT:-$((N / 2))}
dir=$(mktemp -d /tmp/tick-footprint.XXXXXX)
"$BIN" stress --leaders 1 --followers $((N - 1)) --ticks 100000000 --deadline-ms 60000 --out "$dir/run" --json --no-record >/dev/null 2>&1 &
sup=$!
trap 'kill -INT $sup 2>/dev/null || true; wait $sup 2>/dev/null || true; rm -rf "$dir"' EXIT
until [ -s "$dir/run/trace.jsonl" ]; do kill -0 $sup 2>/dev/null || { echo "the run ended before its first tick" >&2; exit 1; }; sleep 0.5; done
sleep 3
r=$(pgrep -f -- " robot .*--id $ROBOT\$" | head -1)
[ -n "$r" ] || r=$(pgrep -f -- " robot .*--id $ROBOT " | head -1)
[ -n "$r" ] || { echo "no robot $ROBOT" >&2; exit 1; }
measure() {
  echo 1 > /proc/$r/clear_refs; sleep 0.015
  awk -v bin="$(basename "$BIN")" '/^[0-9a-f]+-[0-9a-f]+ /{n=$6; if(n=="") n="[anon]"; else if(n ~ /^\/dev\/shm/) n="shm"; else { sub(/.*\//, "", n); if(n==bin) n="binary" } }
       /^Referenced:/{ if($2>0){ kb[n]+=$2 } }
       END{ for(k in kb) printf "%s=%d ", k, kb[k]; printf "\n" }' /proc/$r/smaps
}
echo "robot $ROBOT (pid $r), kB referenced per mapping in ~15 ms:"
echo "  running: $(measure)"
echo "  running: $(measure)"
kill -STOP $r; sleep 0.05
echo "  stopped: $(measure)"
kill -CONT $r
