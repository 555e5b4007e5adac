#!/usr/bin/env bash
# Does a model fit the scenes it trained on better than new scenes of the same generator? A model
# that scores far higher on its training scenes memorises them (more scenes help); one that scores
# about the same on both underfits (capacity or optimisation are the levers, not more scenes).
#   bash scripts/fit_gap.sh [OUT]     # OUT defaults to out/fit_gap
#   TEMPORAL=A.pt SINGLE=B.pt bash scripts/fit_gap.sh OUT   # other checkpoints than the shipped twins
# Seen: the first 24 scenes of out/data/train_more161 and train_hard171 (in the training sets of
# stages AE to AT); unseen: 24 scenes each of the same generator settings and seeds no stage used
# (9161, 9171). Every frame as video, GT boxes, one thread, both twins; a table per run in
# OUT/<twin>_<set>.txt, JSON beside it.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
out=${1:-out/fit_gap}
hard="--occluders --motion-blur --exposure-changes --noise 4"
for seen in out/data/train_more161 out/data/train_hard171; do
  [ -d $seen ] || { echo "fit_gap.sh: $seen is missing (scripts/train_object.sh makes it)" >&2; exit 2; }
done
mkdir -p "$out"
[ -d "$out/unseen9161" ] || videopose synth "$out/unseen9161" --sequences 24 --frames 30 --seed 9161 --width 320 --height 240 --quiet
[ -d "$out/unseen9171" ] || videopose synth "$out/unseen9171" --sequences 24 --frames 30 --seed 9171 --width 320 --height 240 --quiet $hard
first24() { grep -E '^00(0[0-9]|1[0-9]|2[0-3])/' "$1/image_sets/all.txt" > "$2/image_sets/first24.txt"; }
view() {  # $1 a training set, $2 a view of it whose image set first24 lists its first 24 scenes
  mkdir -p "$2/image_sets"
  for f in classes.txt data models; do ln -sfn "$(realpath "$1/$f")" "$2/$f"; done
  first24 "$1" "$2"
}
view out/data/train_more161 "$out/seen161"
view out/data/train_hard171 "$out/seen171"
first24 "$out/unseen9161" "$out/unseen9161"
first24 "$out/unseen9171" "$out/unseen9171"
for twin in temporal single; do
  ckpt=${TEMPORAL:-videopose_ros/weights/videopose_cpu.pt}
  [ $twin = single ] && ckpt=${SINGLE:-videopose_ros/weights/videopose_cpu_single.pt}
  for set in seen161 unseen9161 seen171 unseen9171; do
    videopose eval --data "$out/$set" --checkpoint $ckpt --split first24 --threads 1 --boxes gt --quiet \
      --json "$out/${twin}_$set.json" > "$out/${twin}_$set.txt"
    echo "$twin $set: $(grep '^| ALL' "$out/${twin}_$set.txt")"
  done
done
