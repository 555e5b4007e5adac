# Sourced by the training scripts. synth_once DIR ARGS...: `videopose synth DIR ARGS...` unless DIR
# is there. synth writes through DIR.partial and moves it to DIR when done, so a DIR that exists is
# whole even where a session ended in the middle of a generation (the next run generates it again).
synth_once() {
  [ -d "$1" ] || videopose synth "$1" "${@:2}"
}
