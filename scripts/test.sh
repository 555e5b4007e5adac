#!/usr/bin/env bash
# Run the test suite (creates the virtual environment on first use). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/bootstrap.sh
ruff check .
python -m pytest --runslow "$@"
