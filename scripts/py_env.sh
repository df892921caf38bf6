#!/usr/bin/env bash
# Creates (or reuses) the virtual environment the Python tests use, at ~/.cache/geloc/venv.
set -euo pipefail
cd "$(dirname "$0")/.."
venv="$HOME/.cache/geloc/venv"
if [ ! -x "$venv/bin/python" ]; then
  python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
