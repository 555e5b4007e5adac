# Sourced by the training scripts.
#
# synth_once DIR ARGS...: `videopose synth DIR ARGS...` unless DIR is there. synth writes through
# DIR.partial and moves it to DIR when done, so a DIR that exists is whole even where a session ended
# in the middle of a generation (the next run generates it again).
synth_once() {
  [ -d "$1" ] || videopose synth "$1" "${@:2}"
}

# new_batch DATA SEED HARD_SEED: a batch of training scenes, 400 default ones of SEED
# (DATA/train_moreSEED) and 400 harder ones of HARD_SEED (DATA/train_hardHARD_SEED: occluders, blur,
# exposure changes, noise), 30 frames at 320x240 each; each set is made once.
new_batch() {
  synth_once "$1/train_more$2" --sequences 400 --frames 30 --seed "$2" --width 320 --height 240
  synth_once "$1/train_hard$3" --sequences 400 --frames 30 --seed "$3" --width 320 --height 240 \
    --occluders --motion-blur --exposure-changes --noise 4
}

# scene_batch DATA SEED HARD_SEED MERGED BASE: new_batch's two sets merged after DATA/BASE's into
# DATA/MERGED, made once.
scene_batch() {
  new_batch "$1" "$2" "$3"
  [ -d "$1/$4" ] || videopose merge "$1/$4" "$1/$5" "$1/train_more$2" "$1/train_hard$3"
}
