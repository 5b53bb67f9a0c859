"""Loaded first by pytest. Isolates Blender's user directories BEFORE anything imports bpy, and
skips tier 2 (tests/blender) where bpy is not importable.

Tier 1 (tests/core) imports the add-on's pure half as ``domino_grid.core``; tier 2 enables the
add-on as a Blender extension (tests/blender/conftest.py) and uses that copy only.
"""

import importlib.util
import os
import pathlib
import sys
import tempfile

_ROOT = pathlib.Path(tempfile.mkdtemp(prefix="domino_pytest_"))
if "bpy" not in sys.modules:  # inside a Blender binary bpy is already loaded: nothing to isolate
    for _k, _sub in [
        ("HOME", "home"),
        ("BLENDER_USER_RESOURCES", "res"),
        ("BLENDER_USER_CONFIG", "res/config"),
        ("BLENDER_USER_SCRIPTS", "res/scripts"),
        ("BLENDER_USER_EXTENSIONS", "res/extensions"),
        ("BLENDER_USER_DATAFILES", "res/datafiles"),
    ]:
        (_ROOT / _sub).mkdir(parents=True, exist_ok=True)
        os.environ[_k] = str(_ROOT / _sub)
    os.environ.setdefault("MESA_SHADER_CACHE_DIR", str(_ROOT / "mesa"))

collect_ignore = [] if importlib.util.find_spec("bpy") else ["blender"]

REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]
