#!/usr/bin/env bash
# The main job, from nothing: set up .venv, build the extension zips into dist/, then run the
# demo on the embedded sample site into OUT (default out/demo). Idempotent.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
OUT="${1:-out/demo}"
bash tools/setup_env.sh --only-main
.venv/bin/python tools/build_extension.py
exec .venv/bin/python -m domino_grid demo --out "$OUT"
