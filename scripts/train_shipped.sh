#!/usr/bin/env bash
# The exact commands that made the shipped checkpoints (README, "Training"); hours on two cores.
# Stage 1 trains the single-frame model; stage 2 starts both twins from it and trains them side by
# side for the same number of steps (the same frames seen). STEPS is where stage 2 was stopped.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
STEPS="${STEPS:?set STEPS to the stage-2 step of the shipped snapshots (README)}"
data=out/data runs=out/runs
# data: training scenes (seed 1), validation during training (seed 2), held-out test (seed 3)
videopose synth $data/train --sequences 60 --frames 60 --seed 1 --width 320 --height 240
videopose synth $data/val --sequences 5 --frames 40 --seed 2 --width 320 --height 240
videopose synth $data/test --sequences 10 --frames 60 --seed 3 --width 320 --height 240
# stage 1: single-frame, 2 threads; the paper's loss for 550 steps, then with the translation term
videopose train --config config/train_cpu.yaml --out $runs/stage1_single_run model.temporal=none \
  model.tz=roi_depth loss.translation=0 schedule.size_prior=false schedule.keep_every=500 \
  schedule.max_steps=550
videopose train --resume $runs/stage1_single_run/last.pt --out $runs/stage1_single_run loss.translation=1.0 \
  schedule.max_steps=674
videopose strip $runs/stage1_single_run/last.pt $runs/stage1_single.pt
# stage 2: both twins from stage 1 with box-scale depth, one thread each, run side by side
for kind in temporal single; do
  temporal=rnn; [ $kind = single ] && temporal=none
  videopose train --config config/train_cpu.yaml --out $runs/stage2_$kind model.temporal=$temporal \
    schedule.init_from=$runs/stage1_single.pt schedule.threads=1 schedule.keep_every=200 \
    schedule.max_steps="$STEPS" &
done
wait
videopose strip "$runs/stage2_temporal/step_$(printf %06d "$STEPS").pt" videopose_ros/weights/videopose_cpu.pt --half
videopose strip "$runs/stage2_single/step_$(printf %06d "$STEPS").pt" videopose_ros/weights/videopose_cpu_single.pt --half
