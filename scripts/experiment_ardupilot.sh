#!/usr/bin/env bash
# A thesis experiment flown by the real autopilot firmware: ArduCopter SITL with quad_sim as
# its physics (SIM_JSON, lock step), bridge_node, dcm_node, vslam_node and autopilot_node (the
# stable-mode outer loop sending attitude + thrust targets); recorded and evaluated like scripts/experiment.sh.
#
#   scripts/experiment_ardupilot.sh NAME [--out DIR] [--duration S] [--seed N] [--no-eval]
#   (= scripts/experiment.sh NAME --autopilot ...)
#
# NAME: vision_hold | imu_hold (experiments/NAME_autopilot.yaml). The firmware is
# $ARDUPILOT_SITL (default ../shared/tools/ardupilot-sitl/arducopter beside the workspace) with
# copter.parm beside it ($ARDUPILOT_COPTER_PARM), then the project's parameter files:
# quad_mavlink_bridge/config/extnav.parm (vision to the EKF), contract_rc.parm (channels 5/6 are
# the contract's, not flight modes), quad_sim/config/ardupilot_vehicle.parm (the vehicle) and
# experiments/autopilot.parm (vision yaw only, thrust as thrust on the gimbal).
# SITL binds 0.0.0.0, so this runs only in a private network namespace: as root it makes one
# (unshare -n); otherwise run it under `unshare -n` yourself. Every process started here is
# stopped here, by PID.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
NAME="${1:-}"
[ -n "$NAME" ] && [ -f "$ROOT/experiments/${NAME}_autopilot.yaml" ] || {
  echo "usage: $0 {vision_hold|imu_hold} [--out DIR] [--duration S] [--seed N] [--no-eval]" >&2
  exit 2
}
if [ "$(tail -n +3 /proc/self/net/dev | cut -d: -f1 | tr -d ' ' | sort -u | tr '\n' ' ')" != "lo " ]; then
  if [ -z "${QUAD_IN_NETNS:-}" ] && [ "$(id -u)" = 0 ] && unshare -n true 2>/dev/null; then
    exec unshare -n env QUAD_IN_NETNS=1 bash -c 'ip link set lo up && exec "$0" "$@"' "$0" "$@"
  fi
  echo "experiment: ArduPilot SITL binds 0.0.0.0; run this in a private network namespace" \
       "(as root, or: unshare -rn $0 ...)" >&2
  exit 2
fi
shift
OUT="$ROOT/out/demo"; DURATION=""; SEED=""; EVAL=1
while [ $# -gt 0 ]; do
  case "$1" in
    --out) OUT="$2"; shift 2 ;;
    --duration) DURATION="$2"; shift 2 ;;
    --seed) SEED="$2"; shift 2 ;;
    --no-eval) EVAL=0; shift ;;
    --autopilot) shift ;;
    *) echo "experiment: unknown option $1" >&2; exit 2 ;;
  esac
done
SITL="${ARDUPILOT_SITL:-$ROOT/../shared/tools/ardupilot-sitl/arducopter}"
COPTER_PARM="${ARDUPILOT_COPTER_PARM:-$(dirname "$SITL")/copter.parm}"
[ -x "$SITL" ] || { echo "experiment: no ArduPilot SITL binary at $SITL (set ARDUPILOT_SITL)" >&2; exit 2; }
[ -f "$COPTER_PARM" ] || { echo "experiment: no copter.parm at $COPTER_PARM" >&2; exit 2; }
SITL="$(cd "$(dirname "$SITL")" && pwd)/$(basename "$SITL")"
PARMS="$COPTER_PARM,$ROOT/src/quad_mavlink_bridge/config/extnav.parm"
PARMS="$PARMS,$ROOT/src/quad_mavlink_bridge/config/contract_rc.parm"
PARMS="$PARMS,$ROOT/src/quad_sim/config/ardupilot_vehicle.parm,$ROOT/experiments/autopilot.parm"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
RUN="$OUT/${NAME}_autopilot"
rm -rf "$RUN"; mkdir -p "$RUN/logs" "$RUN/sitl"

# shellcheck source=/dev/null
source "$ROOT/scripts/env.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${QUAD_DOMAIN_ID:-$(( 60 + RANDOM % 40 ))}"
export ROS_LOG_DIR="$RUN/logs/ros"
PARAMS="$ROOT/experiments/${NAME}_autopilot.yaml"
SIM_ARGS=(--params-file "$PARAMS")
FLY_FROM=32.0   # [s] sim time of the scenario's spin-up (30 s) + 2 s
[ -n "$DURATION" ] && SIM_ARGS+=(-p "duration:=$(python -c "print(float('$DURATION'))")")
[ -n "$SEED" ] && SIM_ARGS+=(-p "seed:=$SEED")

# shellcheck source=procs.sh
source "$ROOT/scripts/procs.sh"
# shellcheck source=graph.sh
source "$ROOT/scripts/graph.sh"
trap cleanup EXIT
trap 'exit 130' INT TERM

start bag_record quad_sim bag_record -o "$RUN/bag" --all \
  -x /rosout /parameter_events /vslam/debug_image --ros-args -p use_sim_time:=true
start dcm_node quad_attitude dcm_node --ros-args --params-file "$PARAMS"
# V-SLAM aligns to the autopilot's attitude (/imu/data of the contract = an attitude on Imu)
start vslam_node quad_vslam vslam_node --ros-args --params-file "$PARAMS" \
  -r /imu/data:=/mavlink/attitude
start autopilot_node quad_attitude autopilot_node --ros-args --params-file "$PARAMS"
start_sim
sleep 2.0  # discovery, and sim_node listening for the firmware
(cd "$RUN/sitl" && exec "$SITL" --model JSON:127.0.0.1 --speedup 1 -I0 \
   --home 41.1,29.0,100,0 -w --defaults "$PARMS") > "$RUN/logs/arducopter.log" 2>&1 &
PIDS+=($!); NAMES+=(arducopter)
start bridge_node quad_mavlink_bridge bridge_node --ros-args --params-file \
  "$ROOT/src/quad_mavlink_bridge/config/bridge.yaml" --params-file "$PARAMS"
echo "experiment ${NAME} --autopilot: running ArduCopter SITL (logs in $RUN/logs)"
# ArduPilot refuses to arm for ~13-20 s after boot: retry until it accepts.
if ! "$ROOT/scripts/ros2run" quad_mavlink_bridge arm --timeout 60 --ros-args \
     -p use_sim_time:=true > "$RUN/logs/arm.log" 2>&1; then
  echo "experiment: the autopilot was not armed; see $RUN/logs/arm.log" >&2
  tail -5 "$RUN/logs/arm.log" >&2
  exit 1
fi
wait_sim "experiment ${NAME} --autopilot" || exit 1
echo "experiment ${NAME} --autopilot: bag $RUN/bag"
if [ "$EVAL" = 1 ]; then
    # statistics from the spin-up on (the first 30 s are ArduPilot's boot and arming)
  "$ROOT/scripts/ros2run" quad_sim evaluate "$RUN/bag" --name "${NAME}_autopilot" --out "$OUT" \
    --merge --control-from "$FLY_FROM" --skip "$FLY_FROM"
fi
