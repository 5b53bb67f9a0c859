#!/usr/bin/env bash
# Run every test tier in both Blender versions, from nothing: sets up the venvs, fetches the
# bundled wheels, builds and validates the extension zips (dist/), then runs the whole suite
# (tests/core + tests/blender + tests/browser) through tests/run_in_blender.py under Blender 5.2 LTS (.venv) and
# Blender 4.2 LTS (.venv-4.2), both at once; tests/core is shared between the two (each test in one:
# docs/architecture.md, Tooling). Extra arguments go to pytest (e.g. -k camera).
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
t0=$SECONDS
bash tools/setup_env.sh || exit 1
.venv/bin/python tools/build_extension.py || exit 1
echo "[test] setup + build: $((SECONDS - t0)) s" >&2
status=0
# lint and format (pyproject.toml; core/ruff.toml bans Blender imports in core/)
if .venv/bin/ruff check --quiet . && .venv/bin/ruff format --check --quiet .; then
  echo "[test] ruff: clean" >&2
else
  echo "[test] ruff: problems above (.venv/bin/ruff check --fix . && .venv/bin/ruff format .)" >&2; status=1
fi
# type check of core/ (pyproject.toml [tool.mypy]; about 8 s CPU from a cold cache)
t1=$SECONDS
if .venv/bin/python -m mypy; then
  echo "[test] mypy: clean ($((SECONDS - t1)) s)" >&2
else
  echo "[test] mypy: problems above (run it locally: .venv/bin/python -m mypy; settings in pyproject.toml)" >&2; status=1
fi
# The two Blender halves run at the same time (each is one pytest process, mostly on one core; CI
# has two): Blender 5.2's prints live, Blender 4.2's goes to a log printed when it ends.
# DOMINO_TEST_SERIAL=1 runs them one after the other, both live. Each half has its own pytest
# temporary folder, so neither clears the other's.
work="$(mktemp -d)"
# (on any exit: the Blender 4.2 half and its pytest stop too, the temporary folders go)
trap 'if [ -n "${pid42:-}" ]; then pkill -P "$pid42"; kill "$pid42"; fi 2>/dev/null; rm -rf "$work"' EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
half() {  # half VENV SHARE: the suite in that venv's Blender (tests/core: its SHARE of them)
  local V="$1" share="$2" req="" t1=$SECONDS rc=0
  shift 2
  echo "[test] ===== $("$V/bin/python" -c 'import bpy; print("Blender", bpy.app.version_string)') ($V) =====" >&2
  # the browser tests (tests/browser) must run in the main venv; elsewhere they skip
  if [ "$V" = .venv ]; then req=require; fi
  # tests/core (no Blender in it) is shared between the halves, each test run in one (tests/conftest.py
  # CORE_SHARE_VAR); tests/blender runs in full in both. DOMINO_TEST_FULL=1: tests/core in both too.
  if [ "${DOMINO_TEST_FULL:-0}" = 1 ]; then share=""; fi
  DOMINO_CORE_SHARE="$share" DOMINO_BROWSER_TESTS="$req" \
    "$V/bin/python" tests/run_in_blender.py --basetemp "$work/pytest${V#.venv}" "$@" || rc=1
  echo "[test] $V: $((SECONDS - t1)) s" >&2
  return $rc
}
if [ "${DOMINO_TEST_SERIAL:-0}" = 1 ]; then
  half .venv 1/2 "$@" || status=1
  half .venv-4.2 2/2 "$@" || status=1
else
  # one thread each for OpenBLAS and OpenCV: two halves at once already fill both cores, and BLAS
  # threads that spin-wait for a core the other half holds make both slower than running serially
  export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENCV_FOR_THREADS_NUM=1
  half .venv-4.2 2/2 "$@" > "$work/4.2.log" 2>&1 &
  pid42=$!
  half .venv 1/2 "$@" || status=1
  wait "$pid42" || status=1
  cat "$work/4.2.log" >&2
fi
echo "[test] total: $((SECONDS - t0)) s, $([ $status = 0 ] && echo PASSED || echo FAILED)" >&2
exit $status
