"""Ranking a site's plans beyond their moves: the accuracy tie-break (:func:`_most_accurate`) and the
helpers it shares with the planner (a plan's signature, its revisit photos split off)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ...errors import DominoError
from .result import Plan, PlannedCamera, extra_photo_name

if TYPE_CHECKING:
    from ..site import Site


def _plan_signature(plan: Plan) -> tuple:
    """What two runs' plans must share to be the same plan (tiles per step and every photo's grid)."""
    return (
        tuple((p.kind, p.corner_m, p.yaw_deg, p.steps) for p in plan.placements),
        tuple((c.name, c.step, c.grid.origin_m, c.grid.cols, c.grid.rows) for c in plan.cameras),
    )


def _last_laid_lapses(plan: Plan) -> int:
    """Transitions of ``plan`` where the tile laid last does not stay into the next step."""
    kept, total = (int(x) for x in str(plan.stats.get("last_laid_kept", "0/0")).split("/"))
    return total - kept


def _most_accurate(site: Site, best: tuple, runs: list, limit: int) -> tuple[tuple, dict]:
    """Among the runs' plans with as few failures and moves as ``best``'s, the one whose main photos
    have the lowest predicted world error (:func:`core.plan.leapfrog.extras.predicted_errors_mm`).

    Up to ``limit`` different plans are predicted, least carrying first; ties keep the least carrying.
    Plans where the tile laid last stays into the next step less often than in the least carrying
    one are not considered (Olsen & Hoover's leap, Sec. 5).
    Returns (best, info) with ``info["tie_break"]``: plans compared and the errors before / after.
    """
    from .extras import predicted_errors_mm

    same = sorted((r for r in runs if r[0][:3] == best[0][:3]), key=lambda r: (r[0], r[1]))
    distinct, sigs = [], set()
    for r in same:
        sig = _plan_signature(r[2])
        if sig not in sigs:
            sigs.add(sig)
            distinct.append(r)
    # the paper's leap (the tile laid last stays into the next step): never given up for accuracy
    lapses = [_last_laid_lapses(r[2]) for r in distinct]
    distinct = [r for r, n in zip(distinct, lapses) if n <= lapses[0]]
    if len(distinct) < 2:
        return best, {}
    scored = []
    for rank, (key, _oi, plan, pl) in enumerate(distinct[:limit]):
        main_plan, _ = _split_revisits(plan)
        try:
            err = predicted_errors_mm(site, main_plan, list(main_plan.cameras))[1]
        except DominoError:
            err = None
        scored.append((np.inf if err is None else float(err), rank, key, plan, pl))
    err0 = scored[0][0]
    pick = min(scored, key=lambda x: (x[0], x[1]))
    info = {
        "tie_break": {
            "plans": len(scored),
            "moves": int(best[0][2]),
            "least_carrying_mm": round(err0, 2) if np.isfinite(err0) else None,
            "chosen_mm": round(pick[0], 2) if np.isfinite(pick[0]) else None,
            "order": pick[3].stats.get("order"),
        }
    }
    return (pick[2], pick[3], pick[4]), info


def _split_revisits(plan: Plan) -> tuple[Plan, list]:
    """A camera's later photos (``PlanOptions.revisit``) become its extra photos ``<camera>.sNN``."""
    seen: set = set()
    main, later = [], []
    for c in plan.cameras:
        if c.name in seen:
            later.append(
                PlannedCamera(extra_photo_name(c.name, c.step), c.step, c.grid, c.quality, c.position_hint_m, c.name)
            )
        else:
            seen.add(c.name)
            main.append(c)
    if not later:
        return plan, []
    return replace(plan, cameras=tuple(main)), later
