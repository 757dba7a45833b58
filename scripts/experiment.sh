#!/usr/bin/env bash
# Run one thesis experiment in simulation with the real node graph, record it, evaluate it.
#
#   scripts/experiment.sh NAME [--out DIR] [--duration S] [--realtime] [--seed N]
#                              [--no-eval] [--vslam-params FILE] [--autopilot]
#
# NAME: single_axis | hand_moved | vision_hold | imu_hold  (experiments/NAME.yaml holds the
# parameters of every node; experiments/NAME.nodes lists the nodes it needs).
# Lockstep by default (results do not depend on machine load); --realtime paces the sim by
# the wall clock instead. Writes DIR/NAME/bag (rosbag2, MCAP+zstd), DIR/NAME/logs, and, unless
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
PARAMS="$ROOT/experiments/$NAME.yaml"
read -r -a NODES < "$ROOT/experiments/$NAME.nodes"

# The sim starts only when the recorder and every IMU consumer listen: the bag then holds
# every sample the estimators saw (what makes replays reproduce the live run).
SUBS=1
for node in "${NODES[@]}"; do
  case "$node" in dcm|controller) SUBS=$(( SUBS + 1 )) ;; esac
done
SIM_ARGS=(--params-file "$PARAMS" -p "start_subscribers:=$SUBS")
# Floats for the double parameters even when given as "30".
[ -n "$DURATION" ] && SIM_ARGS+=(-p "duration:=$(python -c "print(float('$DURATION'))")")
[ -n "$SEED" ] && SIM_ARGS+=(-p "seed:=$SEED")
[ "$REALTIME" = 1 ] && SIM_ARGS+=(-p time_mode:=realtime)

# In lockstep with lockstep_vision, a frame's pose is certain to have arrived only from
# t_frame + vision_delay on (the sim waits for its /vslam/status then): the controller uses a
# pose from then on, so every run of the same flight is the same (controller_node's
# vision_delay, the sim's rounded to its physics ticks as the sim rounds it).
CTL_ARGS=()
if [ "$REALTIME" = 0 ]; then
  VISION_DELAY="$(python - "$PARAMS" <<'PY'
import sys
import yaml
p = (yaml.safe_load(open(sys.argv[1])) or {}).get('/sim_node', {}).get('ros__parameters', {})
if p.get('time_mode') == 'lockstep' and p.get('lockstep_vision', False):
    rate = float(p.get('physics_rate_hz', 1200))
    print(round(float(p.get('vision_delay', 0.1)) * rate) / rate)
PY
)"
  [ -n "$VISION_DELAY" ] && CTL_ARGS+=(-p "vision_delay:=$VISION_DELAY")
fi

# shellcheck source=procs.sh
source "$ROOT/scripts/procs.sh"
trap cleanup EXIT
trap 'exit 130' INT TERM

start bag_record quad_sim bag_record -o "$RUN/bag" --zstd --all \
  -x /rosout /parameter_events /vslam/debug_image --ros-args -p use_sim_time:=true
OUTPUTS=()   # the nodes' output topics: recorded from their first message
for node in "${NODES[@]}"; do
  case "$node" in
    dcm) start dcm_node quad_attitude dcm_node --ros-args --params-file "$PARAMS"
         OUTPUTS+=(/imu/data) ;;
    controller) start controller_node quad_attitude controller_node --ros-args \
                  --params-file "$PARAMS" "${CTL_ARGS[@]}"
                OUTPUTS+=(/motors/command /controller/status) ;;
    vslam)
      OUTPUTS+=(/vslam/pose /vslam/status)
      if [ -n "$EXTRA_VSLAM" ]; then
        start vslam_node quad_vslam vslam_node --ros-args --params-file "$PARAMS" \
          --params-file "$EXTRA_VSLAM"
      else
        start vslam_node quad_vslam vslam_node --ros-args --params-file "$PARAMS"
      fi ;;
    *) echo "experiment: unknown node '$node' in $NAME.nodes" >&2; exit 2 ;;
  esac
done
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
T0=$(date +%s.%N)
"$ROOT/scripts/ros2run" quad_sim sim_node --ros-args "${SIM_ARGS[@]}" \
  > "$RUN/logs/sim_node.log" 2>&1 &
SIM_PID=$!
PIDS+=($SIM_PID); NAMES+=(sim_node)
set +e
wait $SIM_PID
SIM_RC=$?
set -e
T1=$(date +%s.%N)
sleep 1.0  # let the recorder take the last messages
cleanup
if [ $SIM_RC -ne 0 ]; then
  echo "experiment $NAME: sim_node exited with $SIM_RC; see $RUN/logs/sim_node.log" >&2
  tail -20 "$RUN/logs/sim_node.log" >&2
  exit 1
fi
python -c "print('experiment $NAME: done in %.1f s wall; bag $RUN/bag' % ($T1 - $T0))"
# A lockstep run is the same on every machine unless an answer timed out (the machine too
# busy for lockstep_timeout): then say so, its figures may differ from another run's.
if [ "$REALTIME" = 0 ]; then
  if grep -q 'lockstep timeouts=[1-9]' "$RUN/logs/sim_node.log" \
     || grep -q 'no /imu/data within' "$RUN/logs/controller_node.log" 2>/dev/null; then
    echo "experiment $NAME: warning: lockstep answers timed out (see $RUN/logs); this run" \
      "depended on the machine's load" >&2
  fi
fi
if [ "$EVAL" = 1 ]; then
  "$ROOT/scripts/ros2run" quad_sim evaluate "$RUN/bag" --name "$NAME" --out "$OUT" --merge
fi
