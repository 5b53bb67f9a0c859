"""Ranking a site's plans beyond their moves: the accuracy tie-break (:func:`_most_accurate`) and the
helpers it shares with the planner (a plan's signature, its revisit photos split off)."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ...errors import DominoError
from .result import Plan, PlannedPhoto, extra_photo_name

if TYPE_CHECKING:
    from collections.abc import Callable

    from ..site import Site
    from .solvability import SolvabilityGuard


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


class PlanErrors:
    """Predicted world error (mm) of a plan's main photos (:func:`core.plan.leapfrog.extras.
    predicted_errors_mm`, revisit photos left out), cached per plan; inf where it cannot be predicted."""

    def __init__(self, site: Site) -> None:
        self.site = site
        self._cache: dict[tuple, float] = {}

    def __call__(self, plan: Plan) -> float:
        """The predicted world error of ``plan``'s main photos, mm (inf: not predictable)."""
        from .extras import predicted_errors_mm

        sig = _plan_signature(plan)
        hit = self._cache.get(sig)
        if hit is None:
            main_plan, _ = _split_revisits(plan)
            try:
                err = predicted_errors_mm(self.site, main_plan, list(main_plan.cameras))[1]
            except DominoError:
                err = None
            hit = self._cache[sig] = np.inf if err is None else float(err)
        return hit

    def known(self, plan: Plan) -> float | None:
        """The predicted world error of ``plan``'s main photos if it was predicted already (mm; None:
        not predicted, or not predictable)."""
        hit = self._cache.get(_plan_signature(plan))
        return None if hit is None or not np.isfinite(hit) else hit


def no_worse_than(
    reference: Plan, error_of: Callable[[Plan], float] | None, guard: SolvabilityGuard
) -> Callable[[Plan], bool]:
    """``keep(plan)``: the test of the local search (:func:`.improve.improve_block_runs`) and the
    accuracy tie-break that a plan is no worse than ``reference`` (the beam search's plan) beyond its
    moves: its worst photo is not weak (:mod:`.solvability`) or no worse than ``reference``'s, the
    tile laid last stays into the next step at least as often (Olsen & Hoover's leap, Sec. 5) and,
    given ``error_of``, its predicted world error is no higher."""
    lapses = _last_laid_lapses(reference)
    worst = max(guard.limit, guard.worst(reference))

    def keep(plan: Plan) -> bool:
        if guard.worst(plan) > worst or _last_laid_lapses(plan) > lapses:
            return False
        # (error_of caches its predictions: the reference's is computed once, when first needed)
        return error_of is None or error_of(plan) <= error_of(reference)

    return keep


def _most_accurate(
    best: tuple, runs: list, limit: int, error_of: Callable[[Plan], float], keep: Callable[[Plan], bool]
) -> tuple[tuple, dict]:
    """Among the runs' plans with as few failures, refused photos and moves as ``best``'s that pass
    ``keep`` (:func:`no_worse_than`), the one whose main photos have the lowest predicted world error
    (``error_of``: :class:`PlanErrors`).

    Up to ``limit`` different plans are predicted, ``best`` first, then least carrying; ties keep
    ``best``, so the plan kept is never less accurate than ``best``. Plans where the tile laid last
    stays into the next step less often than in ``best`` are not considered (Olsen & Hoover's leap,
    Sec. 5). Runs are (key, index, plan, planner) with keys as in :func:`.planner.plan_site`.
    Returns (best, info) with ``info["tie_break"]``: plans compared and the errors before / after.
    """
    same = sorted(
        (r for r in runs if r[0][:4] == best[0][:4] and (r[2] is best[1] or keep(r[2]))),
        key=lambda r: (r[2] is not best[1], r[0], r[1]),
    )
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
    scored = [(error_of(plan), rank, key, plan, pl) for rank, (key, _oi, plan, pl) in enumerate(distinct[:limit])]
    err0 = scored[0][0]
    pick = min(scored, key=lambda x: (x[0], x[1]))
    info = {
        "tie_break": {
            "plans": len(scored),
            "moves": int(best[0][3]),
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
                PlannedPhoto(extra_photo_name(c.name, c.step), c.step, c.grid, c.quality, c.position_hint_m, c.name)
            )
        else:
            seen.add(c.name)
            main.append(c)
    if not later:
        return plan, []
    return replace(plan, cameras=tuple(main)), later
