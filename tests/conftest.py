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
import zlib

import pytest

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

#: tools/test.sh runs the suite in two Blender versions (two Pythons, numpy 2 and 1.26) and sets this to
#: "1/2" in one and "2/2" in the other: each test of tests/core (Blender-free) then runs in one of them,
#: the share a stable hash of its id picks (never the collection order, which may differ between them),
#: while tests/blender and tests/browser run in full in each. Unset (a run of your own): every test.
CORE_SHARE_VAR = "DOMINO_CORE_SHARE"


def core_share(nodeid: str, n: int) -> int:
    """The share (1..n) of the runs split by :data:`CORE_SHARE_VAR` that runs the test ``nodeid``."""
    return zlib.crc32(nodeid.encode("utf-8")) % n + 1


@pytest.hookimpl(trylast=True)  # after -k / -m have chosen: a share of what they leave
def pytest_collection_modifyitems(config, items):
    share = os.environ.get(CORE_SHARE_VAR, "")
    if not share:
        return
    try:
        k, n = (int(x) for x in share.split("/"))
        assert 1 <= k <= n
    except (ValueError, AssertionError):
        raise pytest.UsageError(f"{CORE_SHARE_VAR}={share!r}: give K/N with 1 <= K <= N, e.g. 1/2") from None
    keep, other = [], []
    for item in items:
        in_core = item.nodeid.startswith("tests/core/")
        (other if in_core and core_share(item.nodeid, n) != k else keep).append(item)
    if other and keep:  # (a -k run whose tests are all another share's: they run here too, not none)
        config.hook.pytest_deselected(items=other)
        items[:] = keep
