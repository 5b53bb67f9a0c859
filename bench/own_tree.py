"""Make a benchmark script import ``domino_grid`` from its own source tree.

A copy of the tree (``git archive`` into /tmp, to time main beside a branch) would otherwise import
whichever tree the environment installed: the worktree's code, silently. A script calls
:func:`bind_own_tree` before its first ``domino_grid`` import (``python bench/x.py`` puts bench/ first
on the import path, so ``from own_tree import bind_own_tree`` finds this file)."""

from __future__ import annotations

import importlib.util
import os
import sys

#: The source tree holding this folder (a worktree, a git archive).
TREE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def bind_own_tree() -> None:
    """Import ``domino_grid`` from :data:`TREE`; exit with one line if another tree's is already imported."""
    mod = sys.modules.get("domino_grid")
    if mod is not None:
        if os.path.dirname(os.path.realpath(mod.__file__ or "")) != os.path.realpath(TREE):
            raise SystemExit(f"domino_grid is already imported from {mod.__file__}, not from {TREE}")
        return
    spec = importlib.util.spec_from_file_location(
        "domino_grid", os.path.join(TREE, "__init__.py"), submodule_search_locations=[TREE]
    )
    assert spec is not None and spec.loader is not None  # a file path always gives a loader
    pkg = importlib.util.module_from_spec(spec)
    sys.modules["domino_grid"] = pkg
    spec.loader.exec_module(pkg)
