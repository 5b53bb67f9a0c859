"""Tier 2: the add-on enabled as a real Blender extension (bl_ext.user_default.domino_grid).

Use the ``addon`` fixture's module (``addon.core``, ``addon.bridge``, ``addon.cli``) rather than
``import domino_grid``: one add-on copy per process.
"""

import os
import pathlib

# isort: off
import bpy  # bpy first: it puts addon_utils on the path
import addon_utils

# isort: on
import pytest

SRC = pathlib.Path(__file__).resolve().parents[2]  # repo root = extension root
MODULE = "bl_ext.user_default.domino_grid"


def _enable():
    repo_dir = bpy.utils.user_resource("EXTENSIONS", path="user_default", create=True)
    link = os.path.join(repo_dir, "domino_grid")
    if not os.path.lexists(link):
        os.symlink(SRC, link)
    mod = addon_utils.enable(MODULE, default_set=True, handle_error=None)
    if mod is None:
        raise RuntimeError(f"could not enable {MODULE}")
    return mod


@pytest.fixture(scope="session")
def addon():
    mod = _enable()
    yield mod
    addon_utils.disable(MODULE, default_set=True)


@pytest.fixture(autouse=True)
def fresh_scene():
    bpy.ops.wm.read_homefile(use_empty=True)  # NOT read_factory_settings: that disables extensions
    yield
