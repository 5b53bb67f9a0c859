"""Run the Domino Grid test suite inside Blender (4.2 LTS or newer).

    blender -b --factory-startup --python-exit-code 1 -P tests/run_in_blender.py [-- PYTEST_ARGS...]

It puts the add-on (as ``domino_grid``) and pytest on Blender's path and calls pytest on tests/.
pytest is taken from Blender's Python when present, otherwise installed once with Blender's own
pip into ``.blender_site/py3XX`` (ignored by git). Run Blender with isolated user folders, e.g.
``BLENDER_USER_RESOURCES=$(mktemp -d)``, so the test extension link does not touch your own.

The same script runs under a bpy-module Python (``.venv/bin/python tests/run_in_blender.py``): that
is how CI runs it, since no Blender 4.2+ binary can be installed on our machines.
Exit code: pytest's, with "no tests collected" (5) turned into a failure (1).
"""

import os
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
_IN_BLENDER_BINARY = "bpy" in sys.modules  # the bpy *module* is not imported before pytest runs


def _ensure_pytest() -> None:
    try:
        import pytest  # noqa: F401

        return
    except ImportError:
        pass
    site = ROOT / ".blender_site" / f"py{sys.version_info[0]}{sys.version_info[1]}"
    if not (site / "pytest").exists():
        subprocess.run([sys.executable, "-m", "ensurepip", "--user"], check=False)
        subprocess.run([sys.executable, "-m", "pip", "install", "--target", str(site), "pytest"], check=True)
    sys.path.insert(0, str(site))


def _ensure_addon_importable() -> None:
    try:
        import domino_grid  # noqa: F401

        return
    except ImportError:
        pass
    link_dir = pathlib.Path(tempfile.mkdtemp(prefix="domino_src_"))
    os.symlink(ROOT, link_dir / "domino_grid")
    sys.path.insert(0, str(link_dir))


def main() -> int:
    if "--" in sys.argv:
        argv = sys.argv[sys.argv.index("--") + 1 :]
    else:  # inside a Blender binary sys.argv is Blender's own command line
        argv = [] if _IN_BLENDER_BINARY else sys.argv[1:]
    _ensure_pytest()
    _ensure_addon_importable()
    import pytest

    args = ["-q", "-p", "no:cacheprovider", "--rootdir", str(ROOT), str(ROOT / "tests"), *argv]
    rc = int(pytest.main(args))
    return 1 if rc == 5 else rc


if __name__ == "__main__":
    code = main()
    if _IN_BLENDER_BINARY:
        if code:  # --python-exit-code reacts to an uncaught exception
            raise RuntimeError(f"pytest failed with exit code {code}")
    else:
        sys.exit(code)
