# Sourced by the training scripts. synth_once DIR ARGS...: generate DIR with `videopose synth DIR
# ARGS...` unless it is there, through DIR.partial, so that a run stopped mid-generation (a
# session's end) leaves no half-written set that a later run would take as complete.
synth_once() {
  [ -d "$1" ] && return 0
  rm -rf "$1.partial"
  videopose synth "$1.partial" "${@:2}"
  mv "$1.partial" "$1"
}
