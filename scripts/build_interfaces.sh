#!/usr/bin/env bash
# Build interfaces/vision_msgs and interfaces/tf2_msgs into the virtual environment (the venv is
# the ROS prefix: share/<pkg>/cmake, share/ament_index, lib, site-packages), unless Python already
# imports both (a real ROS install provides them). Called by scripts/bootstrap.sh.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${1:-$repo/.venv}"
py="$venv/bin/python"
if "$py" -c "import vision_msgs.msg, tf2_msgs.msg" 2>/dev/null; then
  exit 0
fi
echo "[interfaces] building vision_msgs and tf2_msgs into $venv" >&2
include="$("$py" -c "import sysconfig; print(sysconfig.get_paths()['include'])")"
numpy_include="$("$py" -c "import numpy; print(numpy.get_include())")"
# The wheels' exported CMake targets name the paths of the machine that built them.
grep -rl "/opt/python/cp311-cp311" "$venv"/share/*/cmake/ 2>/dev/null | while read -r file; do
  sed -i -e "s#/opt/python/cp311-cp311/include/python3.11#$include#g" \
         -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$numpy_include#g" "$file"
done
export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH"
build="$(mktemp -d)"
trap 'rm -rf "$build"' EXIT
for pkg in vision_msgs tf2_msgs; do
  if "$py" -c "import $pkg.msg" 2>/dev/null; then continue; fi
  cmake -S "$repo/interfaces/$pkg" -B "$build/$pkg" -DCMAKE_INSTALL_PREFIX="$venv" -DBUILD_TESTING=OFF \
        -DPython3_EXECUTABLE="$py" -DCMAKE_BUILD_TYPE=Release > "$build/$pkg.log" 2>&1 \
    && cmake --build "$build/$pkg" -j "$(nproc)" >> "$build/$pkg.log" 2>&1 \
    && cmake --install "$build/$pkg" >> "$build/$pkg.log" 2>&1 \
    || { echo "[interfaces] building $pkg failed; the log:" >&2; tail -n 40 "$build/$pkg.log" >&2; exit 1; }
done
"$py" -c "import vision_msgs.msg, tf2_msgs.msg" || { echo "[interfaces] built, but Python cannot import them" >&2; exit 1; }
