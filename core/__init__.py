"""Domino Grid core: camera models, grid finding, calibration and planning.

Pure Python + numpy / scipy / OpenCV. Nothing in this package may import Blender
modules (bpy, bmesh, mathutils, gpu, bpy_extras); ``tests/core/test_layering.py``
enforces it. The sub-packages follow the data flow (docs/architecture.md):

=============  ===============================================================
``geometry``   conventions, transforms, the camera model, undistortion
``target``     the domino tile, its dots and grids
``detect``     the grid finder and its preview
``calib``      correspondences, observations, Tsai, the joint network solver
``plan``       site, tile lattice, coverage, leapfrog, predicted accuracy
``io``         the file formats (survey, result, plan) and exports
``report``     the HTML report and its figures
``sim``        synthetic truth, the sample site, scoring, the demo
=============  ===============================================================

Modules that lived directly in ``core/`` before that split stay importable under their old
names (``core.grid_finder``, ``core.survey_io``, ...): :data:`MOVED_MODULES` maps each to its new
home, and the old name is the very same module object, so scripts written against the old layout
keep working.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys

#: Old module name (relative to ``core``) -> where it lives now.
MOVED_MODULES: dict[str, str] = {
    "conventions": "geometry.conventions",
    "transforms": "geometry.transforms",
    "camera_model": "geometry.camera_model",
    "undistort": "geometry.undistort",
    "grid_finder": "detect.grid_finder",
    "grid_preview": "detect.grid_preview",
    "correspondences": "calib.correspondences",
    "observations": "calib.observations",
    "tsai": "calib.tsai",
    "network_solver": "calib.network_solver",
    "joint": "calib.joint",
    "uncertainty": "calib.uncertainty",
    "site": "plan.site",
    "layout": "plan.layout",
    "coverage": "plan.coverage",
    "leapfrog": "plan.leapfrog",
    "prediction": "plan.prediction",
    "survey_points": "plan.survey_points",
    "presets": "plan.presets",
    "survey_io": "io.survey",
    "plan_io": "io.plan",
    "exports": "io.exports",
    "synthetic": "sim.synthetic",
    "sample_site": "sim.sample_site",
    "scoring": "sim.scoring",
    "demo": "sim.demo",
}


class _MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Resolves ``<core>.<old>[.sub]`` to the module at its new place (the same object)."""

    def __init__(self, core_package: str) -> None:
        self.prefix = core_package + "."
        self._real_specs: dict[str, object] = {}

    def _target(self, fullname: str) -> str | None:
        if not fullname.startswith(self.prefix):
            return None
        head, _, tail = fullname[len(self.prefix) :].partition(".")
        new = MOVED_MODULES.get(head)
        if new is None:
            return None
        return self.prefix + new + ("." + tail if tail else "")

    def find_spec(self, fullname, path=None, target=None):  # noqa: ARG002 (importlib's signature)
        if self._target(fullname) is None:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        target = self._target(spec.name)
        assert target is not None  # find_spec only hands us names it resolved
        module = importlib.import_module(target)
        self._real_specs[spec.name] = module.__spec__
        return module

    def exec_module(self, module) -> None:
        # the import system stamped the alias spec on the module: give it back its own
        real = self._real_specs.pop(module.__spec__.name, None)
        if real is not None:
            module.__spec__ = real


def _install_moved_module_finder() -> None:
    if not any(isinstance(f, _MovedModuleFinder) and f.prefix == __name__ + "." for f in sys.meta_path):
        sys.meta_path.insert(0, _MovedModuleFinder(__name__))


_install_moved_module_finder()
