#!/usr/bin/env bash
# bench/calibration.sh — calibration against known truth (docs/CALIBRATION.md): for each
# emulated world of a grid, `formlog emulate` plays it (SCHED_FIFO 9) while `formlog
# capture` records DURATION s of periodic control of field-loopback; `formlog calibrate`
# then fits the world from the capture alone, and each fitted value is checked against the
# truth: inside its 95 % interval, and within the bounds (noise ±15 %, delay ends ±2 ms,
# uplink loss ±2 points, servo ±15 %). Then the prediction: from the first world's
# captured periodic run, every strategy resimulated over 20 seeds (same initial poses);
# each strategy captured on the same emulated world SEEDS times; predicted against
# captured means of updates and formation d_RMS. Prints markdown tables (docs/RESULTS.md).
#
# Usage: bench/calibration.sh        (GRID=full for 3 noises × 2 losses × 3 servos = 18
#                                     worlds, default GRID=small: 4, GRID=one: the
#                                     prediction's world only; DURATION=30; SEEDS=3;
#                                     NO_BUILD=1 to skip the build)
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q
F=$PWD/target/release/formlog
DURATION=${DURATION:-30}
SEEDS=${SEEDS:-3}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

if [ "${GRID:-small}" = one ]; then
  worlds=("0.01 0 0.1")
elif [ "${GRID:-small}" = full ]; then
  worlds=()
  for n in 0.005 0.01 0.02; do for l in 0 0.05; do for s in 0.05 0.1 0.2; do worlds+=("$n $l $s"); done; done; done
else
  worlds=("0.01 0 0.1" "0.005 0.05 0.05" "0.02 0.05 0.2" "0.01 0.05 0.1")
fi

# capture OUT STRATEGY SEED NOISE LOSS SERVO: one capture against the emulated world.
capture() {
  local out=$1 strategy=$2 seed=$3 noise=$4 loss=$5 servo=$6
  source bench/field_ports.sh
  local world=(--set "world.noise_xy=$noise" --set "world.noise_theta=$(python3 -c "print($noise * 2)")"
               --set "world.loss=$loss" --set "world.servo_tau=$servo" --set "run.seed=$seed"
               --set world.sensor_delay_min=0.05 --set world.network_delay_min=0.005)
  "$F" emulate --scenario field-loopback "${FIELD_SETS[@]}" --set "run.duration=$DURATION" "${world[@]}" \
    --rt-priority 9 --truth "$out.truth.mcap" >/dev/null 2>&1 &
  local emulator=$!
  "$F" capture --scenario field-loopback "${FIELD_SETS[@]}" --set "run.duration=$DURATION" \
    --strategy "$strategy" --out "$out" 2>/dev/null >/dev/null
  wait "$emulator"
}

echo "commit $(git rev-parse --short HEAD), $(nproc) cores, $DURATION s periodic captures of field-loopback"
echo
echo "| noise | loss | servo | fitted noise xy | θ | sensor delay | network delay | uplink loss | servo τ | in interval | within bounds | fit |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
total_in=0; total=0
for w in "${worlds[@]}"; do
  read -r noise loss servo <<<"$w"
  f="$dir/w-$noise-$loss-$servo.mcap"
  capture "$f" periodic 1 "$noise" "$loss" "$servo"
  "$F" calibrate "$f" --json > "$f.json"
  python3 - "$f.json" "$noise" "$loss" "$servo" <<'PY'
import json, sys
cal = json.load(open(sys.argv[1]))
noise, loss, servo = map(float, sys.argv[2:5])
p = {q["key"]: q for q in cal["parameters"]}
truth = {  # key: (truth, bound)
    "world.noise_xy": (noise, 0.15 * noise), "world.noise_theta": (2 * noise, 0.3 * noise),
    "world.sensor_delay_min": (0.05, 0.002), "world.sensor_delay_max": (0.07, 0.002),
    "world.network_delay_min": (0.005, 0.002), "world.network_delay_max": (0.02, 0.002),
    "link.uplink_loss": (loss, 0.02), "world.servo_tau": (servo, 0.15 * servo),
}
inside = within = 0
for k, (t, b) in truth.items():
    lo, hi = p[k]["interval"] or (float("nan"), float("nan"))
    inside += lo <= t <= hi
    within += abs(p[k]["value"] - t) <= b
v = lambda k, s=1: p[k]["value"] * s
print(f"| {noise} | {loss} | {servo} | {v('world.noise_xy'):.4f} | {v('world.noise_theta'):.4f} "
      f"| {v('world.sensor_delay_min', 1e3):.1f}–{v('world.sensor_delay_max', 1e3):.1f} ms "
      f"| {v('world.network_delay_min', 1e3):.1f}–{v('world.network_delay_max', 1e3):.1f} ms "
      f"| {v('link.uplink_loss', 100):.2f} % | {v('world.servo_tau', 1e3):.0f} ms "
      f"| {inside}/{len(truth)} | {within}/{len(truth)} | {cal['fit_check']['residual_ratio']:.2f} |")
PY
done

echo
read -r noise loss servo <<<"${worlds[0]}"
echo "Prediction on the world noise $noise, loss $loss, servo $servo: from its captured periodic run,"
echo "calibrated, each strategy resimulated over 20 seeds from the same initial poses"
echo "(compare --scenario WORLD.toml --seed k), against $SEEDS captures of each on the emulated world."
echo
echo "| strategy | predicted updates | captured updates | ratio | predicted d_RMS | captured d_RMS (true poses) | ratio |"
echo "|---|---|---|---|---|---|---|"
source_run="$dir/w-$noise-$loss-$servo.mcap"
"$F" calibrate "$source_run" --out "$dir/world.toml" >/dev/null
for k in $(seq 1 20); do
  "$F" compare --scenario "$dir/world.toml" --seed "$k" --json > "$dir/predicted-$k.json"
done
for strategy in periodic centralized decentralized; do
  for seed in $(seq 1 "$SEEDS"); do
    capture "$dir/$strategy-$seed.mcap" "$strategy" "$seed" "$noise" "$loss" "$servo"
    # The emulator's truth: the captured run's formation error on the true poses, as the
    # resimulation's is (the capture's own is of the Centre's estimates).
    "$F" info "$dir/$strategy-$seed.mcap.truth.mcap" --json > "$dir/$strategy-$seed.json"
    "$F" info "$dir/$strategy-$seed.mcap" --json > "$dir/$strategy-$seed.capture.json"
  done
  python3 - "$dir" "$strategy" "$SEEDS" <<'PY'
import json, sys, statistics as st
d, strategy, seeds = sys.argv[1], sys.argv[2], int(sys.argv[3])
pred = [json.load(open(f"{d}/predicted-{k}.json"))["strategies"][strategy]["formation"] for k in range(1, 21)]
pu, pd = st.mean(p["updates"] for p in pred), st.mean(p["d_rms_m"] for p in pred)
truth = [json.load(open(f"{d}/{strategy}-{k}.json"))["formation"] for k in range(1, seeds + 1)]
caps = [json.load(open(f"{d}/{strategy}-{k}.capture.json"))["formation"] for k in range(1, seeds + 1)]
cu, cd = st.mean(c["updates"] for c in caps), st.mean(t["d_rms_m"] for t in truth)
print(f"| {strategy} | {pu:.1f} | {cu:.1f} | {pu / cu:.2f} | {pd:.3f} | {cd:.3f} | {pd / cd:.2f} |")
PY
done
