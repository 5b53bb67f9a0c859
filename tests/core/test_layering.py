"""core/ is a library anyone can use without Blender: every core module imports with bpy blocked."""

import pathlib
import subprocess
import sys

CORE = pathlib.Path(__file__).resolve().parents[2] / "core"
BLOCKED = ("bpy", "bmesh", "mathutils", "gpu", "bpy_extras", "addon_utils")


def test_every_core_module_imports_without_blender():
    modules = sorted(
        "domino_grid.core." + ".".join(p.relative_to(CORE).with_suffix("").parts)
        for p in CORE.rglob("*.py")
        if p.name != "__init__.py"
    )
    modules += ["domino_grid.core", "domino_grid.cli", "domino_grid.core.synthetic"]
    code = f"""
import sys, importlib, importlib.abc
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {BLOCKED!r}:
            raise ImportError('blocked Blender module: ' + name)
sys.meta_path.insert(0, Block())
for m in {modules!r}:
    importlib.import_module(m)
print(len({modules!r}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) == len(modules)


def test_no_blender_import_statement_in_core():
    bad = []
    for p in CORE.rglob("*.py"):
        for i, line in enumerate(p.read_text().splitlines(), 1):
            s = line.strip()
            if s.startswith(("import ", "from ")) and s.split()[1].split(".")[0] in BLOCKED:
                bad.append(f"{p.relative_to(CORE)}:{i}: {s}")
    assert not bad, bad


def test_modules_moved_out_of_the_flat_core_keep_their_old_names():
    """Scripts and docs written against the flat core/ still import: the old name is the same module."""
    import importlib

    from domino_grid import core

    for old, new in core.MOVED_MODULES.items():
        assert importlib.import_module(f"domino_grid.core.{old}") is importlib.import_module(f"domino_grid.core.{new}")
    from domino_grid.core.grid_finder import find_grid
    from domino_grid.core.layout import write_dot_template
    from domino_grid.core.leapfrog import plan_site
    from domino_grid.core.synthetic.images import render_floor

    assert find_grid.__module__ == "domino_grid.core.detect.grid_finder"
    assert plan_site is importlib.import_module("domino_grid.core.plan.leapfrog").plan_site
    assert plan_site.__module__ == "domino_grid.core.plan.leapfrog.planner"
    assert write_dot_template.__module__ == "domino_grid.core.plan.layout"
    assert render_floor.__module__ == "domino_grid.core.sim.synthetic.images"
