#!/usr/bin/env bash
# The demo (creates the virtual environment on first use): a small synthetic YCB-Video dataset at
# 640x480 -> MCAP bags -> pose_node over DDS (shipped temporal model) -> the per-object table, an
# animated overlay (estimates yellow, ground truth white) and the recorded MCAP for Foxglove.
# The node runs the backend a user's pose_node picks by default (auto: the fastest for this CPU).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
out="${1:-out/demo}"
rm -rf "$out"
echo "== 1/3 synthetic dataset"
videopose synth "$out/ycb" --sequences 2 --frames 45 --seed 2026 --width 640 --height 480
echo "== 2/3 YCB-Video layout -> MCAP bags"
videopose convert "$out/ycb" "$out/bags" --jobs 2
echo "== 3/3 bag -> pose_node (over DDS) -> per-object table"
videopose replay "$out/bags/0001" --live --rate 0.33 --backend auto --record "$out/run.mcap" --gif "$out/overlay.gif" \
  --report "$out/report.json" --node-log "$out/node.log"
echo "demo outputs in $out: report.json, overlay.gif, run/ (MCAP for Foxglove), node.log"
