#!/usr/bin/env bash
# bench/ros2_live.sh — the ROS 2 live transport beside UDP, in one run of this script: the
# same periodic capture (a decision every 10 ms) of DURATION s (default 20), once on
# field-loopback (formlog's UDP protocol) and once on ros2-loopback (rmw_zenoh's wire, the
# emulator hosting the router on a free loopback port). For each, the round trip a pose
# makes into a Twist, leg by leg on this machine's one clock:
#   in   — the camera's send to the Centre's read (the recording: each measurement's MCAP
#          publish time, the device's send, against its log time, the Centre's read);
#   tick — how late the Centre woke for each decision (formlog.end's tick lateness);
#   out  — the Centre's send to the robot's take (UDP: each ack's received_at_ns less its
#          sent_at_ns; ROS 2: the emulator's command delays, from each Twist's attachment).
# The emulated world's network delay and loss are set to 0 on both. The decision itself waits for the next 10 ms tick; that wait is the controller's, the
# same on both transports, and is left out.
# COLD_BUILD=1 first measures the binary's cold release build with its default features, with
# `sqlite` and with `ros2-live`, each in an empty target directory (about 30 min on 2 cores).
#
# Usage: bench/ros2_live.sh   (DURATION=10 for a short run, NO_BUILD=1 to skip the build,
#                              COLD_BUILD=1 for the build times)
# Needs python3 (with venv); the mcap reader is installed, pinned, under target/tmp.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -n "${COLD_BUILD:-}" ]; then
  # CPU seconds (user + sys) are what another load on the machine changes least.
  for features in "" "--features sqlite" "--features ros2-live"; do
    cold=$(mktemp -d)
    TIMEFORMAT='%R %U %S'
    t=$( { time CARGO_TARGET_DIR="$cold" cargo build --release --locked -q -p formlog $features 2>"$cold.log"; } 2>&1 ) || { echo "cold build ${features:-(default features)} failed:"; tail -5 "$cold.log"; exit 2; }
    read -r wall user sys <<<"$t"
    crates=$(find "$cold/release/deps" -name '*.rlib' | sed 's/-[0-9a-f]*\.rlib$//' | sort -u | wc -l)
    echo "cold build ${features:-(default features)}: ${wall%.*} s wall, $(python3 -c "print(round($user + $sys))") CPU-s, $crates library crates"
    rm -rf "$cold"
  done
fi
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q -p formlog --features ros2-live
F=target/release/formlog
venv=target/tmp/bench-python-mcap-1.3.0
if ! [ -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q mcap==1.3.0
fi
source bench/field_ports.sh
DURATION=${DURATION:-20}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
router=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
ROS2_SETS=(--set "field.ros2.router=[\"tcp/127.0.0.1:$router\"]")
# The emulated world's own network delay and loss off, so the legs are the transports'.
WORLD=(--set world.network_delay_min=0 --set world.network_delay_max=0 --set world.loss=0)

# One capture: emulator at a lower priority (in a lab the devices are other machines).
capture() {
  local scenario=$1 name=$2
  shift 2
  nice -n 15 "$F" emulate --scenario "$scenario" "$@" --set run.duration="$DURATION" --json \
    >"$dir/$name.emulate.json" 2>"$dir/$name.emulate.log" &
  local emulator=$!
  sleep 0.5
  "$F" capture --scenario "$scenario" "$@" --strategy periodic --set run.duration="$DURATION" \
    --out "$dir/$name.mcap" 2>"$dir/$name.capture.log"
  wait "$emulator"
  "$F" replay "$dir/$name.mcap" >/dev/null
  "$F" info "$dir/$name.mcap" --json >"$dir/$name.info.json"
}
capture field-loopback udp "${FIELD_SETS[@]}" "${WORLD[@]}"
capture ros2-loopback ros2 "${ROS2_SETS[@]}" "${WORLD[@]}"

echo "commit $(git rev-parse --short HEAD), $(nproc) cores, ${DURATION} s periodic capture on each transport (both re-execute exactly)"
"$venv/bin/python" - "$dir" <<'PY'
import json, sys
from mcap.reader import make_reader

d = sys.argv[1]

def q(xs, p):
    s = sorted(xs)
    return s[round((len(s) - 1) * p)] / 1e6 if s else float("nan")

def legs(name):
    inbound, acks = [], []
    with open(f"{d}/{name}.mcap", "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic.endswith("/measurement"):
                inbound.append(m.log_time - m.publish_time)
            elif channel.topic.endswith("/ack"):
                a = json.loads(m.data)
                if a.get("received_at_ns") is not None:
                    acks.append(a["received_at_ns"] - a["sent_at_ns"])
    tick = json.load(open(f"{d}/{name}.info.json"))["field"]["tick_lateness_ns"]
    if name == "ros2":
        out = json.load(open(f"{d}/ros2.emulate.json"))["stats"]["command_delay_ns"]
        out_p = (out["p50"] / 1e6, out["p99"] / 1e6, out["ticks"])
    else:
        out_p = (q(acks, 0.5), q(acks, 0.99), len(acks))
    return (q(inbound, 0.5), q(inbound, 0.99), len(inbound)), (tick["p50"] / 1e6, tick["p99"] / 1e6), out_p

print(f"{'transport':<10} {'in p50':>8} {'in p99':>8} {'tick p50':>9} {'tick p99':>9} {'out p50':>8} {'out p99':>8} {'sum p50':>8}   (ms; poses, commands timed)")
for name in ["udp", "ros2"]:
    i, t, o = legs(name)
    print(f"{name:<10} {i[0]:8.3f} {i[1]:8.3f} {t[0]:9.3f} {t[1]:9.3f} {o[0]:8.3f} {o[1]:8.3f} {i[0] + t[0] + o[0]:8.3f}   ({i[2]} poses, {o[2]} commands)")
PY
