#!/usr/bin/env bash
# Runs every test: set-up (scripts/setup.sh), lint, the packages' unit tests (colcon test) and
# the workspace integration tests (test/, real executables over DDS).
# The output ends with pytest's summary line; the exit code is non-zero if anything failed.
#
# Usage: scripts/test.sh [pytest args for the integration tests, e.g. -k bags]
# When run as root, the tests run in a private network namespace (nothing leaves the machine,
# and concurrent runs cannot see each other's DDS traffic); QUAD_NO_NETNS=1 disables that.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"

if [ -z "${QUAD_IN_NETNS:-}" ]; then
  # --bench: the peers, among them MAVProxy, the real ground station a bridge test uses.
  scripts/setup.sh --bench || exit 1
  if [ "$(id -u)" = 0 ] && [ -z "${QUAD_NO_NETNS:-}" ] && command -v unshare >/dev/null \
     && unshare -n true 2>/dev/null; then
    exec unshare -n env QUAD_IN_NETNS=1 bash -c 'ip link set lo up && exec "$0" "$@"' \
      "$0" "$@"
  fi
fi

# shellcheck source=/dev/null
source scripts/env.sh
export ROS_LOG_DIR="$ROOT/log/test_ros"
mkdir -p "$ROS_LOG_DIR"
status=0

echo "== lint (flake8, ament_flake8 settings)"
if flake8 src test bench scripts/*.py; then echo "lint: clean"; else status=1; fi

echo "== package unit tests (colcon test)"
if ! colcon test --return-code-on-test-failure --event-handlers console_direct+ \
       --pytest-args -q -p no:cacheprovider; then
  status=1
  colcon test-result --verbose || true
fi

echo "== integration tests (test/)"
python -m pytest test -q -p no:cacheprovider "$@"
rc=$?
[ $rc -eq 0 ] || status=1
exit $status
