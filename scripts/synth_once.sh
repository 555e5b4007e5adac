# Sourced by the training scripts.
#
# synth_once DIR ARGS...: `videopose synth DIR ARGS...` unless DIR is there. synth writes through
# DIR.partial and moves it to DIR when done, so a DIR that exists is whole even where a session ended
# in the middle of a generation (the next run generates it again).
synth_once() {
  [ -d "$1" ] || videopose synth "$1" "${@:2}"
}

# scene_batch DATA SEED HARD_SEED MERGED [BASE...]: a batch of training scenes, 400 default ones of SEED
# (DATA/train_moreSEED) and 400 harder ones of HARD_SEED (DATA/train_hardHARD_SEED: occluders, blur,
# exposure changes, noise), 30 frames at 320x240 each, merged (after the scenes of each DATA/BASE
# given) into DATA/MERGED; each set is made once.
scene_batch() {
  local data=$1 more=$1/train_more$2 harder=$1/train_hard$3
  synth_once "$more" --sequences 400 --frames 30 --seed "$2" --width 320 --height 240
  synth_once "$harder" --sequences 400 --frames 30 --seed "$3" --width 320 --height 240 \
    --occluders --motion-blur --exposure-changes --noise 4
  local bases=() base
  for base in "${@:5}"; do bases+=("$data/$base"); done
  [ -d "$data/$4" ] || videopose merge "$data/$4" "${bases[@]}" "$more" "$harder"
}
