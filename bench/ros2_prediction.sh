#!/usr/bin/env bash
# bench/ros2_prediction.sh — issue 24's end-to-end on the emulator: a periodic capture of a
# world we choose is exported as a ROS 2 bag (`formlog export`, plain Twist commands and
# `--stamped` TwistStamped ones), imported back (`formlog import`, every camera's pose
# topic of each robot, fixtures' field-loopback scenario), calibrated from the bag alone
# and compared (`compare RUN --runs 20`): every strategy's predicted updates and d_RMS
# against SEEDS captures of each strategy on the same world, beside the prediction from
# the capture itself (docs/ROS2.md).
#
# Usage: bench/ros2_prediction.sh   DURATION=30, SEEDS=3, NO_BUILD=1 to skip the build.
# WORLD="NOISE LOSS SERVO GAIN" (default "0.01 0 0.1 1", bench/calibration.sh's first).
set -euo pipefail
cd "$(dirname "$0")/.."
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q
DURATION=${DURATION:-30}
SEEDS=${SEEDS:-3}
WORLD=${WORLD:-0.01 0 0.1 1}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
cp target/release/formlog "$dir/formlog"
F=$dir/formlog
source bench/emulated_world.sh

echo "commit $(git rev-parse --short HEAD), $(nproc) cores, $DURATION s captures of field-loopback, world \"$WORLD\" (noise, loss, servo, gain), $(date -u +%F); Centre ${centre:-at normal priority}"
capture "$dir/source.mcap" periodic 100 "$WORLD"
map=$dir/map.toml
{
  echo 'strategy = "periodic"'
  for r in 1 2 3; do
    echo "[[robots]]"
    echo "pose = [\"/camera_1/robot_$r/pose\", \"/camera_2/robot_$r/pose\", \"/camera_3/robot_$r/pose\", \"/camera_4/robot_$r/pose\"]"
    echo "cmd_vel = \"/robot_$r/cmd_vel\""
  done
} > "$map"
for kind in twist stamped; do
  stamped=(); [ "$kind" = twist ] || stamped=(--stamped)
  "$F" export "$dir/source.mcap" --format ros2 --out "$dir/bag-$kind" "${stamped[@]}" >/dev/null
  "$F" import "$dir/bag-$kind" --scenario field-loopback --map "$map" --out "$dir/imported-$kind.mcap" >/dev/null
done
captures "$dir/p" "$WORLD"
predict "From the periodic capture itself (seed 100):" "$dir/source.mcap" "$dir/p"
predict "From its bag with Twist commands (applied at their receive time), imported:" "$dir/imported-twist.mcap" "$dir/p"
predict "From its bag with TwistStamped commands (stamped with their instant to apply), imported:" "$dir/imported-stamped.mcap" "$dir/p"
echo
echo "What each calibrated (servo τ, gain, sensor delay):"
for f in source imported-twist imported-stamped; do
  python3 - "$dir/$f.mcap.json" "$f" <<'PY'
import json, sys
p = {q["key"]: q["value"] for q in json.load(open(sys.argv[1]))["parameters"]}
print(f"- {sys.argv[2]}: τ {p['world.servo_tau'] * 1e3:.1f} ms, gain {p['world.gain']:.4f}, "
      f"sensor delay {p['world.sensor_delay_min'] * 1e3:.1f}–{p['world.sensor_delay_max'] * 1e3:.1f} ms")
PY
done
