#!/usr/bin/env bash
# The main job: set-up, then the simulated thesis experiments with report and plots.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
scripts/setup.sh
echo "demo: the simulated flight experiments are not available yet in this revision."
echo "      Available now: the rosbag2 tools (see README: bag_record, bag_play, bag_info)."
exit 1
