#!/usr/bin/env bash
# bench/field.sh — tick lateness (p50/p99/max) and the recorder queue's high-water mark of a
# live capture: `formlog emulate` and `formlog capture` on loopback, periodic control (the
# busiest strategy: a decision every 10 ms; STRATEGY=centralized|decentralized for the
# others), field-loopback for DURATION s (default 65). Then what makes the capture
# evidence: log times monotone on every topic, every acknowledged command received by its
# robot at or after its logged send, and an exact re-execution.
# Targets on a 2-core machine: p99 ≤ 1 ms, max ≤ 5 ms, no queue overflow.
#
# Usage: bench/field.sh            (DURATION=10 for a short run, NO_BUILD=1 to skip the build,
#                                   NICE=0 for the emulator at the capture's priority,
#                                   REPEAT=9 for the stress run: every datagram the devices
#                                   send goes out 10 times, the copies refused as replays,
#                                   SLOW_VIEWER=1 for a live view with a viewer that subscribes
#                                   to everything and never reads: bench/slow_viewer.py,
#                                   FLOOR=1 to measure first the machine's own wake-up
#                                   latency: cyclictest, SCHED_FIFO 10, every 10 ms for as
#                                   long; apt-get install rt-tests)
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q
F=target/release/formlog
source bench/field_ports.sh
DURATION=${DURATION:-65}
if [ -n "${FLOOR:-}" ]; then
  # What no program on this machine can beat: a thread that only sleeps and wakes.
  max_us=$(cyclictest -m -p 10 -i 10000 -l $(( DURATION * 100 )) -q | awk '/^T:/ {print $NF}')
  echo "machine floor (cyclictest, SCHED_FIFO 10, ${DURATION} s every 10 ms): max wake-up latency ${max_us} us"
fi
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
# In a lab the devices are other machines; here they share 2 cores with the Centre, so the
# emulator runs at a lower priority (NICE=0 to measure them competing as equals).
nice -n "${NICE:-15}" "$F" emulate --scenario field-loopback "${FIELD_SETS[@]}" --set run.duration="$DURATION" \
  --set field.faults.repeat="${REPEAT:-0}" >"$dir/emulate.log" 2>&1 &
emulator=$!
sleep 0.3
live=()
if [ -n "${SLOW_VIEWER:-}" ]; then
  port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
  live=(--live-view "127.0.0.1:$port")
  python3 bench/slow_viewer.py "127.0.0.1:$port" 2>"$dir/viewer.log" &
  viewer=$!
  trap 'kill "$viewer" 2>/dev/null; rm -rf "$dir"' EXIT
fi
STRATEGY=${STRATEGY:-periodic}
"$F" capture --scenario field-loopback "${FIELD_SETS[@]}" --strategy "$STRATEGY" --set run.duration="$DURATION" \
  "${live[@]}" --out "$dir/run.mcap" 2>"$dir/capture.log"
wait "$emulator"
echo "commit $(git rev-parse --short HEAD), $(nproc) cores, ${DURATION} s $STRATEGY field-loopback capture, each device datagram sent $(( ${REPEAT:-0} + 1 ))x${SLOW_VIEWER:+, with a viewer that never reads}"
"$F" info "$dir/run.mcap" --json >"$dir/info.json"
python3 - "$dir/info.json" <<'PY'
import json, sys
f = json.load(open(sys.argv[1]))["field"]
l = f["tick_lateness_ns"]
ms = lambda key: l[key] / 1e6
print(f"ticks {l['ticks']}: lateness p50 {ms('p50'):.3f} ms, p99 {ms('p99'):.3f} ms, max {ms('max'):.3f} ms")
print(f"recorder queue high-water {f['queue_high_water']} messages; rejected datagrams {f['rejected']['total']}")
live = json.load(open(sys.argv[1])).get("live_view")
if live:
    print(f"live view: {live['viewers_max']} viewers at most, {live['published']} published, {live['dropped']} dropped")
print("targets: p99 <= 1 ms", "met" if l["p99"] <= 1e6 else "MISSED", "| max <= 5 ms", "met" if l["max"] <= 5e6 else "MISSED")
PY
[ -z "${SLOW_VIEWER:-}" ] || cat "$dir/viewer.log"
"$F" replay "$dir/run.mcap" | tail -1
# Observed times: per topic, log times never go backwards; a command's receipt by its robot
# (its ack's stamp, on the Centre's clock) is never before the logged send.
"$F" cat "$dir/run.mcap" | python3 -c '
import json, sys
last, backwards, acked, early, unacked = {}, 0, 0, 0, 0
for line in sys.stdin:
    r = json.loads(line)
    t, topic = r["log_time_ns"], r["topic"]
    backwards += t < last.get(topic, 0)
    last[topic] = t
    if topic.endswith("/ack"):
        m = r["message"]
        if m["received_at_ns"] is None:
            unacked += 1
        else:
            acked += 1
            early += m["received_at_ns"] < m["sent_at_ns"]
print(f"log times backwards on {backwards} of {len(last)} topics'"'"' messages; commands acked {acked}, "
      f"received before their logged send {early}, unacknowledged {unacked}")
'
