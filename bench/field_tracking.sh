#!/usr/bin/env bash
# bench/field_tracking.sh — how a live capture tracks against the simulation: for each
# strategy, a DURATION s (default 65) field-loopback capture with `formlog emulate --truth`,
# its d_RMS against the emulator's true poses, and `formlog compare` on paper-lab (the same
# parameters, simulated) for the same strategy and seed. Target: within 25 %.
#
# Usage: bench/field_tracking.sh    (DURATION=10 for a short run, NO_BUILD=1 to skip the build)
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q
F=target/release/formlog
DURATION=${DURATION:-65}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
echo "commit $(git rev-parse --short HEAD), $(nproc) cores, ${DURATION} s field-loopback captures against paper-lab simulated"
echo "| strategy | d_RMS captured, against the truth [m] | d_RMS simulated [m] | ratio | robot updates captured / simulated |"
echo "|---|---|---|---|---|"
for strategy in periodic centralized decentralized; do
  source bench/field_ports.sh
  nice -n 15 "$F" emulate --scenario field-loopback "${FIELD_SETS[@]}" --set run.duration="$DURATION" \
    --truth "$dir/$strategy-truth.mcap" >/dev/null 2>&1 &
  emulator=$!
  sleep 0.3
  "$F" capture --scenario field-loopback "${FIELD_SETS[@]}" --strategy "$strategy" \
    --set run.duration="$DURATION" --out "$dir/$strategy.mcap" 2>/dev/null
  wait "$emulator"
  "$F" info "$dir/$strategy.mcap" --truth "$dir/$strategy-truth.mcap" --json >"$dir/field.json"
  "$F" compare --strategies "$strategy" --set run.duration="$DURATION" --json >"$dir/sim.json"
  python3 - "$strategy" "$dir/field.json" "$dir/sim.json" <<'PY'
import json, sys
strategy, field, sim = sys.argv[1], json.load(open(sys.argv[2])), json.load(open(sys.argv[3]))
f = field["against_truth"]["formation"]["d_rms_m"]
s = sim["strategies"][strategy]["formation"]
ratio = f / s["d_rms_m"]
mark = "" if abs(ratio - 1) <= 0.25 else " (MISSED)"
print(f"| {strategy} | {f:.3f} | {s['d_rms_m']:.3f} | {ratio:.2f}{mark} | {field['formation']['updates']} / {s['updates']} |")
PY
done
