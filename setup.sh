#!/usr/bin/env bash
# One-command install: .venv with Python 3.12 and pano with its dev extra.
# pybullet 3.2.7 ships wheels up to CPython 3.11 only, so on 3.12 it is compiled from its
# official source once (about 5 minutes on 2 cores), against numpy (pip's isolated build would
# leave numpy support out: 30-50 % slower renders), and the wheel kept in pano's cache.
# Running this again is quick: it reinstalls only when pyproject.toml or this file changed.
set -euo pipefail
cd "$(dirname "$0")"

NUMPY="numpy>=2.0,<2.3"  # lerobot 0.6's range; pybullet is compiled against it
PYBULLET=3.2.7

is312() { "$1" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; }

PY=${PYTHON:-}
if [ -z "$PY" ]; then
    candidates=(python3.12 python3 python)
    if command -v pyenv >/dev/null 2>&1; then  # pyenv's newest 3.12, installed or not selected
        v=$(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.[0-9]+)?$' | sort -V | tail -1 || true)
        [ -n "$v" ] && candidates=("$(pyenv prefix "$v")/bin/python3.12" "${candidates[@]}")
    fi
    for c in "${candidates[@]}"; do
        if command -v "$c" >/dev/null 2>&1 && is312 "$c"; then PY=$c; break; fi
    done
fi
if [ -z "$PY" ] || ! is312 "$PY"; then
    echo "setup.sh: Python 3.12 is required (what lerobot 0.6 needs; Ubuntu 24.04 ships it); set PYTHON=/path/to/python3.12" >&2
    exit 2
fi

if [ ! -x .venv/bin/python ] || ! is312 .venv/bin/python; then
    rm -rf .venv
    echo "setup.sh: creating .venv with $("$PY" --version)"
    "$PY" -m venv .venv
fi

stamp=.venv/.pano-installed
want=$(cat pyproject.toml setup.sh | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && .venv/bin/python -c 'import pano_dataset, pybullet' 2>/dev/null; then
    echo "setup.sh: .venv is up to date"
    exit 0
fi

pip() { .venv/bin/python -m pip --disable-pip-version-check "$@"; }
pip install --quiet --upgrade pip
pip install --quiet "$NUMPY" setuptools wheel

numpy_pybullet() { .venv/bin/python -c 'import pybullet, sys; sys.exit(0 if pybullet.isNumpyEnabled() else 1)' 2>/dev/null; }
if ! numpy_pybullet; then
    wheels="${XDG_CACHE_HOME:-$HOME/.cache}/pano/wheels/cp312-numpy$(.venv/bin/python -c 'import numpy; print(numpy.__version__.split(".")[0])')"
    mkdir -p "$wheels"
    if ! ls "$wheels"/pybullet-$PYBULLET-*.whl >/dev/null 2>&1; then
        echo "setup.sh: compiling pybullet $PYBULLET from its source with numpy support (once, about 5 minutes; kept in $wheels)"
        pip wheel --quiet --no-build-isolation --no-deps "pybullet==$PYBULLET" -w "$wheels"
    fi
    pip install --quiet --no-deps "$wheels"/pybullet-$PYBULLET-*.whl
    numpy_pybullet || { echo "setup.sh: the installed pybullet has no numpy support" >&2; exit 1; }
fi

echo "setup.sh: installing pano and its dependencies (lerobot 0.6, torch: a few minutes the first time)"
pip install -e '.[dev]'
echo "$want" > "$stamp"
echo "setup.sh: done. Try: .venv/bin/pano-dataset envs"
