# Source this file: activates .venv, points the ament/CMake prefix at it, sources the built
# workspace, and sets the DDS settings this project runs with.
#   source scripts/env.sh                  (after scripts/setup.sh)
#   source scripts/env.sh --no-workspace   (venv only; used by setup.sh before the first build)
_QROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=/dev/null
source "$_QROOT/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_QROOT/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_QROOT/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_QROOT/log/ros}"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_QROOT/scripts/fastdds.xml}"
export PYTHONDONTWRITEBYTECODE=1
if [ "${1:-}" != "--no-workspace" ] && [ -f "$_QROOT/install/setup.bash" ]; then
  # colcon's setup scripts reference unset variables; relax nounset around them.
  _qset="$-"; set +u
  # shellcheck source=/dev/null
  source "$_QROOT/install/setup.bash"
  case "$_qset" in *u*) set -u ;; esac
fi
unset _QROOT _qset
