#!/usr/bin/env bash
# The main job: set-up, then the thesis experiments in simulation with the real node graph
# (lockstep), recorded as rosbag2 bags, evaluated against ground truth, with plots.
#
#   scripts/demo.sh [--out DIR] [--quick]
#
# Runs hand_moved (gimbal rig moved by hand, IMU vs V-SLAM), vision_hold (closed loop on the
# vision attitude, RC yaw steps) and imu_hold (the same on the IMU, as the baseline).
# Default output folder: out/demo. --quick runs 15 s versions.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
OUT="$ROOT/out/demo"
QUICK=0
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --quick) QUICK=1; shift ;;
    -h|--help) sed -n 2,10p "$0"; exit 0 ;;
    *) echo "demo.sh: unknown option $1 (use --out DIR, --quick)" >&2; exit 2 ;;
  esac
done
EXPS=(hand_moved vision_hold imu_hold)
declare -A DUR=([hand_moved]=40 [vision_hold]=40 [imu_hold]=40)
if [ "$QUICK" = 1 ]; then DUR=([hand_moved]=15 [vision_hold]=15 [imu_hold]=15); fi
total=0; for e in "${EXPS[@]}"; do total=$(( total + ${DUR[$e]} )); done

scripts/setup.sh
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
rm -f "$OUT/report.json" "$OUT/summary.md"
echo
echo "demo: ${#EXPS[@]} experiments, ${total} s of simulated flight in lockstep (640x480 camera"
echo "      at 60 Hz, IMU at 200 Hz). On a 2-core machine this takes about $(( total / 60 ))-$(( total * 3 / 2 / 60 + 1 )) minutes."
echo "      Output: $OUT"
echo
t0=$(date +%s)
for e in "${EXPS[@]}"; do
  scripts/experiment.sh "$e" --out "$OUT" --duration "${DUR[$e]}"
done
t1=$(date +%s)
# shellcheck source=/dev/null
source scripts/env.sh
python scripts/demo_summary.py "$OUT/report.json"
echo
echo "demo: finished in $(( t1 - t0 )) s"
echo "  bags:    $(for e in "${EXPS[@]}"; do printf '%s ' "$OUT/$e/bag"; done)"
echo "  report:  $OUT/report.json  and  $OUT/summary.md"
echo "  plots:   $OUT/plots/"
echo "  TUM:     $OUT/tum/   (e.g. evo_ape tum $OUT/tum/hand_moved_truth.tum $OUT/tum/hand_moved_vslam.tum)"
echo "  replay:  scripts/replay.sh $OUT/hand_moved/bag --out $OUT/replay"
