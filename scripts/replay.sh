#!/usr/bin/env bash
# Replay a recorded flight's sensor topics into fresh estimators and evaluate the result:
# how changes to dcm_node / vslam_node are judged on recorded (simulated or real) flights.
#
#   scripts/replay.sh BAG [--out DIR] [--rate R] [--params FILE] [--name NAME] [--skip S]
#
# Plays BAG (without its estimate topics and /clock) with bag_play --clock into dcm_node and
# vslam_node (use_sim_time), records their outputs together with the replayed topics into
# DIR/NAME/bag, then runs evaluate into DIR. --params: a ROS parameter file for the nodes
# (default experiments/replay.yaml). The replay is in lockstep with V-SLAM (bag_play waits
# for the /vslam/status of every image), so results do not depend on machine load; --rate
# sets the pacing in between (default 1.0). --skip: seconds at the start left out of the
# statistics (evaluate's --skip; default 1.5: past vslam_node's align_delay of 1.0 s and the
# frames around it, which evaluate counts from the bag's first truth, vslam_node from its
# first image).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BAG="${1:-}"
[ -n "$BAG" ] && [ -d "$BAG" ] || { echo "usage: $0 BAG [--out DIR] [--rate R]" >&2; exit 2; }
BAG="$(cd "$BAG" && pwd)"
shift
OUT="$ROOT/out/replay"; RATE=1.0; PARAMS="$ROOT/experiments/replay.yaml"; NAME=""; SKIP=1.5
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --rate) RATE="$2"; shift 2 ;;
    --params) PARAMS="$2"; shift 2 ;;
    --name) NAME="$2"; shift 2 ;;
    --skip) SKIP="$2"; shift 2 ;;
    *) echo "replay.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[ -n "$NAME" ] || NAME="$(basename "$(dirname "$BAG")")_replay"
mkdir -p "$OUT"; OUT="$(cd "$OUT" && pwd)"
RUN="$OUT/$NAME"
case "$BAG/" in
  "$RUN"/*) echo "replay.sh: the run folder $RUN would hold the bag $BAG: choose another --out or --name" >&2; exit 2 ;;
esac
rm -rf "$RUN"; mkdir -p "$RUN/logs"
# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${QUAD_DOMAIN_ID:-$(( 60 + RANDOM % 40 ))}"
export ROS_LOG_DIR="$RUN/logs/ros"
"$ROOT/scripts/ros2run" quad_sim bag_info --no-verify "$BAG" > /dev/null  # clear error if bad

# shellcheck source=procs.sh
source "$ROOT/scripts/procs.sh"
trap cleanup EXIT
trap 'exit 130' INT TERM
start bag_record quad_sim bag_record -o "$RUN/bag" --all -x /rosout /parameter_events \
  /camera/image_raw /vslam/debug_image --ros-args -p use_sim_time:=true
start dcm_node quad_attitude dcm_node --ros-args --params-file "$PARAMS"
start vslam_node quad_vslam vslam_node --ros-args --params-file "$PARAMS"
# The recorder must have subscribed the estimators' outputs before the first frame (a reliable
# message published before the match is lost to it): wait for its log lines.
for _ in $(seq 300); do
  grep -q 'subscribed /vslam/pose ' "$RUN/logs/bag_record.log" 2>/dev/null \
    && grep -q 'subscribed /vslam/status ' "$RUN/logs/bag_record.log" \
    && grep -q 'subscribed /imu/data ' "$RUN/logs/bag_record.log" && break
  sleep 0.1
done
grep -q 'subscribed /vslam/pose ' "$RUN/logs/bag_record.log" \
  || echo "replay: warning: bag_record has not subscribed /vslam/pose after 30 s" >&2
sleep 1.0
echo "replay: playing $BAG at rate $RATE"
# --wait-for-subscribers: every replayed topic's publisher has matched a subscriber (the
# recorder, which subscribes a topic only once it sees its publisher; dcm_node; vslam_node)
# before the first message: a sample published before the match is lost to its reader.
"$ROOT/scripts/ros2run" quad_sim bag_play "$BAG" --rate "$RATE" --clock --delay 1.0 \
  --wait-for-subscribers --lockstep /camera/image_raw:/vslam/status --exclude /clock /imu/data /vslam/pose /vslam/pose_cov /vslam/status /vslam/map \
  /vslam/debug_image /rosout /parameter_events
sleep 1.0
cleanup
"$ROOT/scripts/ros2run" quad_sim evaluate "$RUN/bag" --name "$NAME" --out "$OUT" --merge \
  --skip "$SKIP"
