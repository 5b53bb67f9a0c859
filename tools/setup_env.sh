#!/usr/bin/env bash
# Set up everything the commands and tests need, from nothing, idempotently:
#   system libraries that bpy links (Debian), .venv (Blender 5.2 LTS: Python 3.13 + bpy 5.2.3) and
#   .venv-4.2 (Blender 4.2 LTS: Python 3.11 + bpy 4.2.23), the add-on importable as `domino_grid`,
#   and (not with --only-main) Debian's chromium + playwright in .venv for the browser tests.
# Re-running is cheap: a venv is rebuilt only when requirements/constraints.txt changed.
# Usage: tools/setup_env.sh [--only-main]
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
ONLY_MAIN=0; [ "${1:-}" = "--only-main" ] && ONLY_MAIN=1
log() { printf '[setup] %s\n' "$*" >&2; }

# --- system libraries (bpy links X11/GL libs even headless; Cycles needs libgomp) -------------
SYS_PKGS="libx11-6 libxrender1 libxfixes3 libxi6 libxkbcommon0 libsm6 libice6 libgl1 libxcb1 libxext6 libxxf86vm1 libgomp1 libegl1"
missing=""
for p in $SYS_PKGS; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
if [ -n "$missing" ]; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    log "installing system libraries:$missing"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
  else
    log "missing system libraries:$missing (install them with your package manager)"; exit 1
  fi
fi

# --- the browser for the browser tests (tests/browser: Debian's chromium driven by playwright;
# the test command only, never bundled; playwright never downloads a browser of its own) -------
if [ "$ONLY_MAIN" != 1 ] && ! dpkg -s chromium >/dev/null 2>&1; then
  if command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
    log "installing chromium (browser tests)"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    log "chromium is missing (apt-get install chromium): the browser tests will fail"
  fi
fi

find_python() {  # $1 = 3.13 or 3.11
  local v="$1" c
  for c in "python$v" "$HOME/.pyenv/versions/$v"*/bin/python /usr/bin/python$v /usr/local/bin/python$v; do
    if "$c" -c "import sys; assert sys.version_info[:2] == tuple(map(int, '$v'.split('.')))" >/dev/null 2>&1; then
      "$c" -c 'import sys; print(sys.executable)'; return 0
    fi
  done
  return 1
}

SETUP_VERSION=1   # bump to force a rebuild of the venvs
STAMP_SRC="$( { cat requirements/constraints.txt; echo "$SETUP_VERSION"; } | sha256sum | cut -c1-16)"

make_venv() {  # $1 = dir, $2 = python version
  local dir="$1" ver="$2" py
  if [ -x "$dir/bin/python" ] && [ "$(cat "$dir/.domino_stamp" 2>/dev/null)" = "$STAMP_SRC" ]; then
    log "$dir is up to date"
  else
    py="$(find_python "$ver")" || { log "Python $ver not found (pyenv install $ver)"; exit 1; }
    log "creating $dir with $py"
    rm -rf "$dir"
    "$py" -m venv "$dir"
    "$dir/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
    if [ "$ver" = "3.11" ]; then
      "$dir/bin/python" -m pip install -q --disable-pip-version-check -c requirements/constraints.txt bpy numpy scipy pytest
      "$dir/bin/python" -m pip install -q --disable-pip-version-check --no-deps -c requirements/constraints.txt opencv-python-headless
    else
      "$dir/bin/python" -m pip install -q --disable-pip-version-check -c requirements/constraints.txt bpy numpy scipy opencv-python-headless pytest ruff mypy playwright
    fi
    echo "$STAMP_SRC" > "$dir/.domino_stamp"
  fi
  # the add-on importable as `domino_grid` from any folder, whatever the checkout is called
  local purelib
  purelib="$("$dir/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  ln -sfn "$ROOT" "$purelib/domino_grid"
}

make_bare_venv() {  # $1 = bare dir, $2 = full venv: bpy + numpy + pytest WITHOUT cv2/scipy, to prove
  # that an installed extension zip brings its own wheels (tests/blender/test_extension_install.py).
  # Its site-packages links the full venv's packages except opencv and scipy: no second download.
  local dir="$1" full="$2" src dst name
  if [ -x "$dir/bin/python" ] && [ "$(cat "$dir/.domino_stamp" 2>/dev/null)" = "$STAMP_SRC" ]; then
    return 0
  fi
  rm -rf "$dir"
  "$(readlink -f "$full/bin/python")" -m venv --without-pip "$dir"
  src="$("$full/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  dst="$("$dir/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')"
  for entry in "$src"/*; do
    name="$(basename "$entry")"
    case "$name" in
      cv2|opencv*|scipy|scipy-*|scipy.libs|domino_grid|_distutils_hack|distutils-precedence.pth|pip|pip-*|playwright|playwright-*) continue ;;
    esac
    ln -sfn "$entry" "$dst/$name"
  done
  echo "$STAMP_SRC" > "$dir/.domino_stamp"
  log "created $dir (no cv2 / scipy of its own)"
}

make_venv .venv 3.13
make_bare_venv .venv-bare .venv
if [ "$ONLY_MAIN" != 1 ]; then
  make_venv .venv-4.2 3.11
  make_bare_venv .venv-bare-4.2 .venv-4.2
fi
log "environments ready"
