#!/usr/bin/env bash
# Create .venv (first use) and install the pinned requirements and the package itself.
# Sourced by scripts/demo.sh and scripts/test.sh; re-installs only when requirements.txt or
# setup.py changed since the last install.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
stamp="$venv/.installed-requirements"
if [ ! -x "$venv/bin/python" ]; then
  echo "[bootstrap] creating $venv" >&2
  python3 -m venv "$venv"
fi
wanted="$(cat "$repo/requirements.txt" "$repo/setup.py" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$wanted" ]; then
  echo "[bootstrap] installing requirements (first use takes a few minutes)" >&2
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r "$repo/requirements.txt"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e "$repo"
  echo "$wanted" > "$stamp"
fi
# vision_msgs and tf2_msgs: from a ROS install when there is one, else built from interfaces/
bash "$repo/scripts/build_interfaces.sh" "$venv"
export PATH="$venv/bin:$PATH"
