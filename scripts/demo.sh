#!/usr/bin/env bash
# The main job: set-up, then the thesis experiments in simulation with the real node graph
# (lockstep), recorded as rosbag2 bags, evaluated against ground truth, with plots.
#
#   scripts/demo.sh [--out DIR] [--quick]
#
# Runs hand_moved (gimbal rig moved by hand, IMU vs V-SLAM), vision_hold (closed loop on the
# vision attitude, RC yaw steps) and imu_hold (the same on the IMU, as the baseline); then
# imports the shared real recordings with motion-capture truth (EuRoC V1_01 micro: a real MAV's
# camera and IMU; TUM RGB-D fr1_rpy, first 12 s: a hand-held camera turning at up to 180 deg/s)
# and replays them through dcm_node + vslam_node, scored beside the simulated flights.
# Default output folder: out/demo. --quick runs 15 s versions. The real recordings are read
# from ../shared/data beside the workspace (QUAD_DATA=DIR elsewhere); missing ones are skipped.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
OUT="$ROOT/out/demo"
QUICK=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --quick) QUICK=1; shift ;;
    -h|--help) sed -n 2,14p "$0"; exit 0 ;;
    *) echo "demo.sh: unknown option $1 (use --out DIR, --quick)" >&2; exit 2 ;;
  esac
done
EXPS=(hand_moved vision_hold imu_hold)
# (the RC yaw steps of vision_hold / imu_hold are at 12, 20 and 28 s; the hand moves from 2 s)
declare -A DUR=([hand_moved]=25 [vision_hold]=32 [imu_hold]=32)
if [ "$QUICK" = 1 ]; then DUR=([hand_moved]=15 [vision_hold]=15 [imu_hold]=15); fi
total=0; for e in "${EXPS[@]}"; do total=$(( total + ${DUR[$e]} )); done

scripts/setup.sh
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
rm -f "$OUT/report.json" "$OUT/summary.md"
echo
echo "demo: ${#EXPS[@]} experiments, ${total} s of simulated flight in lockstep (640x480 camera"
echo "      at 60 Hz, IMU at 200 Hz), then 18 s of real recordings replayed. On a 2-core machine"
echo "      this takes about 3 minutes."
echo "      Output: $OUT"
echo
t0=$(date +%s)
for e in "${EXPS[@]}"; do
  scripts/experiment.sh "$e" --out "$OUT" --duration "${DUR[$e]}"
done
# shellcheck source=/dev/null
source scripts/env.sh

# real recordings: name, dataset folder, bag_import options
DATA="${QUAD_DATA:-$(cd "$ROOT/.." && pwd)/shared/data}"
REAL=()
for spec in "euroc_v101|euroc_v101_micro|--duration 6" "tum_fr1_rpy|tum_fr1_rpy_first_half|"; do
  IFS='|' read -r name folder opts <<< "$spec"
  if [ ! -d "$DATA/$folder" ]; then
    echo "demo: $DATA/$folder not found: $name skipped"
    continue
  fi
  rm -rf "$OUT/real/$name"
  # shellcheck disable=SC2086
  scripts/ros2run quad_sim bag_import "$DATA/$folder" -o "$OUT/real/$name" --quiet $opts
  # lockstep with V-SLAM: every frame processed whatever the pacing, so paced at 3x
  scripts/replay.sh "$OUT/real/$name" --params "$OUT/real/${name}_replay.yaml" --out "$OUT" \
    --name "$name" --rate 3
  REAL+=("$name")
done
t1=$(date +%s)
python scripts/demo_summary.py "$OUT/report.json"
echo
echo "demo: finished in $(( t1 - t0 )) s"
echo "  bags:    $(for e in "${EXPS[@]}" "${REAL[@]}"; do printf '%s ' "$OUT/$e/bag"; done)"
echo "  report:  $OUT/report.json  and  $OUT/summary.md"
echo "  plots:   $OUT/plots/"
echo "  TUM:     $OUT/tum/   (e.g. evo_ape tum $OUT/tum/hand_moved_truth.tum $OUT/tum/hand_moved_vslam.tum)"
echo "  replay:  scripts/replay.sh $OUT/hand_moved/bag --out $OUT/replay"
