# bench/emulated_world.sh — sourced by the benches that capture emulated worlds
# (bench/calibration.sh, bench/ros2_prediction.sh): `capture` records one run of a world we
# choose, `captures` SEEDS runs of each strategy, `predict` compares a run's predictions
# with them. The caller sets F (a copy of the binary, so a build meanwhile cannot change
# it), DURATION and SEEDS.

# The Centre runs at SCHED_FIFO 8 where the bench may (root, chrt): a lab's Centre has its
# machine to itself, and on a shared one other work makes its reads late, which the
# network delay then shows (up to 80 ms beside a compiler, against 20 ms alone).
centre=""
if chrt -f 8 true 2>/dev/null; then centre="chrt -f 8"; fi

# capture OUT STRATEGY SEED "NOISE LOSS SERVO GAIN" [EMULATOR SETS...]: one capture of the
# emulated world, its truth beside it (OUT.truth.mcap).
capture() {
  local out=$1 strategy=$2 seed=$3 noise loss servo gain
  read -r noise loss servo gain <<<"$4"
  shift 4
  source bench/field_ports.sh
  local world=(--set "world.noise_xy=$noise" --set "world.noise_theta=$(python3 -c "print($noise * 2)")"
               --set "world.loss=$loss" --set "world.servo_tau=$servo" --set "world.gain=$gain"
               --set "run.seed=$seed" --set world.sensor_delay_min=0.05 --set world.network_delay_min=0.005)
  "$F" emulate --scenario field-loopback "${FIELD_SETS[@]}" --set "run.duration=$DURATION" "${world[@]}" "$@" \
    --rt-priority 9 --truth "$out.truth.mcap" >/dev/null 2>&1 &
  local emulator=$!
  $centre "$F" capture --scenario field-loopback "${FIELD_SETS[@]}" --set "run.duration=$DURATION" \
    --strategy "$strategy" --out "$out" 2>/dev/null >/dev/null
  wait "$emulator"
}

# predict TITLE SOURCE PREFIX: `compare SOURCE --runs 20` against the captures PREFIX-STRATEGY-SEED.
predict() {
  local title=$1 source_run=$2 prefix=$3
  "$F" calibrate "$source_run" --json > "$source_run.json"
  "$F" compare "$source_run" --runs 20 --json > "$source_run.predicted.json"
  echo
  echo "$title"
  python3 - "$source_run.json" <<'PY'
import json, sys
fit = json.load(open(sys.argv[1]))["fit_check"]
print(f"fit check: {fit['verdict']}" + "".join(f"; {m}" for m in fit["misfits"]))
PY
  echo
  echo "| strategy | predicted updates | captured updates | ratio | predicted d_RMS | captured d_RMS (true poses) | ratio |"
  echo "|---|---|---|---|---|---|---|"
  for strategy in periodic centralized decentralized; do
    python3 - "$source_run.predicted.json" "$prefix" "$strategy" "$SEEDS" <<'PY'
import json, sys, statistics as st
pred, prefix, strategy, seeds = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
p = json.load(open(pred))["strategies"][strategy]["formation"]
pu, pd = p["updates_avg"], p["d_rms_avg"]
truth = [json.load(open(f"{prefix}-{strategy}-{k}.truth.json"))["formation"] for k in range(1, seeds + 1)]
caps = [json.load(open(f"{prefix}-{strategy}-{k}.json"))["formation"] for k in range(1, seeds + 1)]
cu, cd = st.mean(c["updates"] for c in caps), st.mean(t["d_rms_m"] for t in truth)
print(f"| {strategy} | {pu:.1f} | {cu:.1f} | {pu / cu:.2f} | {pd:.3f} | {cd:.3f} | {pd / cd:.2f} |")
PY
  done
}

# captures PREFIX "WORLD" [EMULATOR SETS...]: SEEDS captures of each strategy, with their info.
captures() {
  local prefix=$1 w=$2
  shift 2
  for strategy in periodic centralized decentralized; do
    for seed in $(seq 1 "$SEEDS"); do
      capture "$prefix-$strategy-$seed.mcap" "$strategy" "$seed" "$w" "$@"
      "$F" info "$prefix-$strategy-$seed.mcap" --json > "$prefix-$strategy-$seed.json"
      "$F" info "$prefix-$strategy-$seed.mcap.truth.mcap" --json > "$prefix-$strategy-$seed.truth.json"
    done
  done
}

