#!/usr/bin/env bash
# The demo (creates the virtual environment on first use): a small synthetic YCB-Video dataset,
# its summary and a preview picture. Later issues extend it to bag -> node -> per-object table.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
out="${1:-out/demo}"
rm -rf "$out"
videopose synth "$out/ycb" --sequences 2 --frames 30 --seed 0
videopose preview "$out/ycb" --sequence 0000 --out "$out/preview.png"
