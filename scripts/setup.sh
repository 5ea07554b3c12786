#!/usr/bin/env bash
# One-time set-up: a project-local Python virtual environment (.venv, git-ignored) holding
# PyTorch 2.13.0, whose libtorch tch 0.26 links against (see .cargo/config.toml), the
# Python `mcap` reader and `jsonschema` validator that the end-to-end tests use to check the
# logs independently (tests/check_mcap.py), and `ezc3d` (with numpy), the C3D reader the mocap
# crate's differential test compares against (tests/ezc3d_dump.py); and, through npm (the
# versions pinned by tests/foxglove/package-lock.json), Foxglove's published JSON Schemas
# (`@foxglove/schemas`), written to tests/foxglove/jsonschema (git-ignored), against which
# check_mcap.py also validates the log's foxglove.* messages.
# Idempotent: does nothing when the right versions are already installed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
if ! .venv/bin/python -c 'import importlib.metadata as m, sys; v = {p: m.version(p) for p in ("torch", "mcap", "jsonschema", "ezc3d", "numpy")}; sys.exit(0 if v["torch"].startswith("2.13.0") and v["mcap"] == "1.6.0" and v["jsonschema"] == "4.26.0" and v["ezc3d"] == "1.7.2" and v["numpy"] == "2.4.6" else 1)' 2>/dev/null; then
    # The wheels take about 4.7 GB installed; --no-cache-dir keeps pip from holding a second
    # copy in ~/.cache/pip (a CI run once failed with "No space left on device" here).
    free_kb=$(df -Pk . | awk 'NR == 2 { print $4 }')
    if [ "${free_kb:-0}" -lt $((8 * 1024 * 1024)) ]; then
        echo "setup: warning: $((free_kb / 1024)) MB free in $(pwd); PyTorch 2.13.0 with its CUDA wheels takes 4.7 GB once installed, and pip needs room for the downloaded wheels too" >&2
    fi
    .venv/bin/pip install --quiet --disable-pip-version-check --no-cache-dir torch==2.13.0 mcap==1.6.0 jsonschema==4.26.0 ezc3d==1.7.2 numpy==2.4.6
fi
.venv/bin/python -c 'import torch; print("libtorch", torch.__version__, "at", torch.__path__[0])'

# Foxglove's JSON Schemas: npm ci from the lock file, then one JSON file per schema.
fox=tests/foxglove
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
    echo "setup: node and npm are needed for Foxglove's schemas ($fox/package.json); install Node.js with npm 7 or later (the lock file is lockfileVersion 3)" >&2
    exit 1
fi
want=$(node -p "require('./$fox/package-lock.json').packages['node_modules/@foxglove/schemas'].version")
if [ "$(cat "$fox/jsonschema/VERSION" 2>/dev/null)" != "$want" ]; then
    have=$(node -p "require('./$fox/node_modules/@foxglove/schemas/package.json').version" 2>/dev/null || true)
    if [ "$have" != "$want" ]; then
        (cd "$fox" && npm ci --no-audit --no-fund --loglevel=error)
    fi
    node "$fox/dump-schemas.js" "$fox/jsonschema"
fi
echo "foxglove schemas $(cat "$fox/jsonschema/VERSION") in $fox/jsonschema"
