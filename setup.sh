#!/usr/bin/env bash
# One-command install: creates .venv (Python 3.11) and installs pano with its dev extra.
# Running it again is quick: it reinstalls only when pyproject.toml changed.
set -euo pipefail
cd "$(dirname "$0")"

PY=${PYTHON:-}
if [ -z "$PY" ]; then
    for c in python3.11 python3 python; do
        if command -v "$c" >/dev/null 2>&1 && "$c" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
            PY=$c; break
        fi
    done
fi
if [ -z "$PY" ]; then
    echo "setup.sh: Python 3.11 is required (pybullet ships wheels up to CPython 3.11); set PYTHON=/path/to/python3.11" >&2
    exit 2
fi

if [ ! -x .venv/bin/python ]; then
    echo "setup.sh: creating .venv with $("$PY" --version)"
    "$PY" -m venv .venv
fi

stamp=.venv/.pano-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && .venv/bin/python -c 'import pano_dataset' 2>/dev/null; then
    echo "setup.sh: .venv is up to date"
    exit 0
fi

.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install -e '.[dev]'
echo "$want" > "$stamp"
echo "setup.sh: done. Try: .venv/bin/pano-dataset envs"
