"""The planner's per-photo solvability guard: no plan gives a camera a grid its own Tsai would refuse.

Every photo is first solved alone by per-camera Tsai (core.calib.tsai), which refuses a view whose
predicted relative std of f exceeds ``TsaiOptions.max_rel_std_f`` (f and the distance Tz are not
separable: a small, distant or nearly frontal grid). The joint network prediction the planner's
accuracy tie-break ranks plans by does not ask that question, so the guard asks it of every planned
photo with the same function as Tsai's refusal (:func:`core.calib.tsai.planned_rel_std_f`, the
planned camera and the planned grid's dots, no photo), at the prediction's dot sigma (never below
Tsai's own ``sigma_floor_px``):

- a photo is **refused** when that std exceeds Tsai's threshold: :func:`core.plan.leapfrog.plan_site`
  ranks plans by their refused photos right after the cameras they fail to plan (such a plan is kept
  only when every run has one);
- a photo is **weak** when it exceeds :data:`GUARD_FRACTION` of the threshold (a margin of 2: the
  real photo's dot noise, pose and lens differ from the plan's): the local search and the accuracy
  tie-break never choose a plan whose worst photo is weak and worse than the worst photo of the
  beam search's plan they start from (:func:`core.plan.leapfrog.ranking.no_worse_than`), and the
  plan returned names its weak photos in its warnings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ...calib.tsai import TsaiOptions, planned_rel_std_f
from ..prediction import DEFAULT_SIGMA_PX

if TYPE_CHECKING:
    from ...geometry.camera_model import TsaiCamera
    from ...target import GridSpec
    from ..site import Site
    from .result import Plan

#: a planned photo is weak above this fraction of Tsai's refusal threshold (``max_rel_std_f``): the
#: photo's real pose, lens and dot noise differ from the plan's (a margin of 2; the default of
#: ``PlanOptions.weak_fraction``)
GUARD_FRACTION = 0.5

#: the dot localisation std the guard assumes, px: the prediction's, at least Tsai's test floor
GUARD_SIGMA_PX = max(DEFAULT_SIGMA_PX, TsaiOptions.sigma_floor_px)


def guard_limit(fraction: float = GUARD_FRACTION) -> float:
    """The largest predicted relative std of f a planned photo may have (dimensionless)."""
    return float(fraction * TsaiOptions.max_rel_std_f)


class SolvabilityGuard:
    """Predicted relative std of f of the planned photos of one site, cached per camera and grid.

    Args:
        site: the site (its cameras' planned poses and lenses).
        sigma_px: dot localisation std, px.
        limit: largest allowed predicted relative std of f (:func:`guard_limit`).
    """

    def __init__(self, site: Site, sigma_px: float = GUARD_SIGMA_PX, limit: float | None = None) -> None:
        self.site = site
        self.sigma_px = float(sigma_px)
        self.limit = guard_limit() if limit is None else float(limit)
        self._cameras: dict[str, TsaiCamera] = {}
        self._cache: dict[tuple, float] = {}

    def rel_std_f(self, camera_name: str, grid: GridSpec) -> float:
        """Predicted relative std of f of ``camera_name``'s single view of ``grid`` (inf: some dot
        does not image)."""
        key = (camera_name, tuple(np.round(grid.origin_m, 6)), grid.cols, grid.rows)
        hit = self._cache.get(key)
        if hit is None:
            cam = self._cameras.get(camera_name)
            if cam is None:
                cam = self._cameras[camera_name] = self.site.camera(camera_name).to_camera()
            hit = self._cache[key] = planned_rel_std_f(cam, grid.points_world_m(), self.sigma_px)
        return hit

    def weak_photos(self, plan: Plan, limit: float | None = None) -> tuple[tuple[str, float], ...]:
        """(photo name, predicted relative std of f) of every photo of ``plan`` above ``limit``
        (default: the guard's)."""
        lim = self.limit if limit is None else float(limit)
        out = []
        for c in plan.cameras:
            r = self.rel_std_f(c.camera_name, c.grid)
            if r > lim:
                out.append((c.name, r))
        return tuple(out)

    def refused(self, plan: Plan) -> int:
        """Photos of ``plan`` whose single view Tsai would refuse (above ``TsaiOptions.max_rel_std_f``)."""
        return len(self.weak_photos(plan, TsaiOptions.max_rel_std_f))

    def worst(self, plan: Plan) -> float:
        """The largest predicted relative std of f of ``plan``'s photos (0 without photos)."""
        return max((self.rel_std_f(c.camera_name, c.grid) for c in plan.cameras), default=0.0)

    def warning(self, name: str, rel_std_f: float) -> str:
        """The plan warning of a weak photo: what Tsai will say and what to change."""
        pct = "unbounded" if not np.isfinite(rel_std_f) else f"{100 * rel_std_f:.1f}% of f"
        return (
            f"{name}: its planned grid shows too little perspective for its own Tsai solve (predicted std "
            f"of f {pct} at {self.sigma_px:g} px; Tsai refuses above {100 * TsaiOptions.max_rel_std_f:.0f}%, "
            f"the planner keeps {100 * self.limit:.1f}%): aim it at nearer floor, tilt it further from "
            "straight down, or use a longer lens"
        )
