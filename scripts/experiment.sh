#!/usr/bin/env bash
# Run one thesis experiment in simulation with the real node graph, record it, evaluate it.
#
#   scripts/experiment.sh NAME [--out DIR] [--duration S] [--realtime] [--seed N]
#                              [--no-eval] [--vslam-params FILE] [--autopilot]
#
# NAME: single_axis | hand_moved | vision_hold | imu_hold  (experiments/NAME.yaml holds the
# parameters of every node; experiments/NAME.nodes lists the nodes it needs).
# Lockstep by default (results do not depend on machine load); --realtime paces the sim by
# the wall clock instead. Writes DIR/NAME/bag (rosbag2, MCAP), DIR/NAME/logs, and, unless
# --no-eval, the evaluation into DIR (report.json is merged across experiments).
# Every process started here is stopped here, by PID.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
NAME="${1:-}"
# --autopilot: the same experiment flown by ArduPilot SITL (scripts/experiment_ardupilot.sh).
for arg in "$@"; do
  [ "$arg" = --autopilot ] && exec "$ROOT/scripts/experiment_ardupilot.sh" "$@"
done
[ -n "$NAME" ] && [ -f "$ROOT/experiments/$NAME.yaml" ] || {
  echo "usage: $0 {single_axis|hand_moved|vision_hold|imu_hold} [--out DIR] [--duration S]" \
       "[--realtime] [--seed N] [--no-eval]" >&2
  exit 2
}
shift
OUT="$ROOT/out/demo"; DURATION=""; REALTIME=0; SEED=""; EVAL=1; EXTRA_VSLAM=""
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --duration) DURATION="$2"; shift 2 ;;
    --realtime) REALTIME=1; shift ;;
    --seed) SEED="$2"; shift 2 ;;
    --no-eval) EVAL=0; shift ;;
    --vslam-params) EXTRA_VSLAM="$2"; shift 2 ;;
    *) echo "experiment.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
RUN="$OUT/$NAME"
rm -rf "$RUN"; mkdir -p "$RUN/logs"

# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# A domain of our own unless the caller chose one.
export ROS_DOMAIN_ID="${QUAD_DOMAIN_ID:-$(( 60 + RANDOM % 40 ))}"
export ROS_LOG_DIR="$RUN/logs/ros"
# shellcheck source=procs.sh
source "$ROOT/scripts/procs.sh"
# shellcheck source=graph.sh
source "$ROOT/scripts/graph.sh"
trap cleanup EXIT
trap 'exit 130' INT TERM
# The sim starts only when the recorder and every IMU consumer listen: the bag then holds
# every sample the estimators saw (what makes replays reproduce the live run).
graph_setup "$NAME" 1 "$REALTIME" "$DURATION" "$SEED"

start bag_record quad_sim bag_record -o "$RUN/bag" --all \
  -x /rosout /parameter_events /vslam/debug_image --ros-args -p use_sim_time:=true
start_graph "$EXTRA_VSLAM"   # OUTPUTS: recorded from their first message
# The sim starts the clock once the recorder and the IMU consumers listen to it; before that,
# the recorder must have subscribed the nodes' outputs (a reliable message published before
# the match is lost to it): wait for its log lines (the nodes and their peers are up then).
for _ in $(seq 300); do
  missing=0
  for topic in "${OUTPUTS[@]}"; do
    grep -q "subscribed $topic " "$RUN/logs/bag_record.log" 2>/dev/null || missing=1
  done
  [ $missing = 0 ] && break
  sleep 0.1
done
[ $missing = 0 ] || echo "experiment: warning: bag_record has not subscribed every output" \
  "of ${NODES[*]} after 30 s; starting anyway" >&2
echo "experiment $NAME: running (logs in $RUN/logs)"
run_sim "experiment $NAME" || exit 1
echo "experiment $NAME: bag $RUN/bag"
if [ "$EVAL" = 1 ]; then
  "$ROOT/scripts/ros2run" quad_sim evaluate "$RUN/bag" --name "$NAME" --out "$OUT" --merge
fi
