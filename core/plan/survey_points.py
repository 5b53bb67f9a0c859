"""Which tiles to survey: the few placements whose measured position most reduces the predicted
world error of the whole network (``plan --survey-tiles N``, the demo).

Without any absolute reference the tile chain's heading random-walks along the deployment
(0.05 deg per adjoinment): the far cameras' world error is the chain's drift, which no photo of a
barely overlapping network observes (docs/benchmarks/network.md). A handful of tiles whose corner
the crew measures from the walls (tape or laser, about 2 mm) pins the chain down. This module
picks them greedily: at every round, the candidate whose survey (an absolute prior of
``sigma_m`` / ``sigma_yaw_deg``) gives the smallest predicted RMS world error over every planned
dot of every camera (the joint network covariance from the plan alone, Pedersini Eq. 10 / A.5,
propagated to the floor) joins the set; then single swaps (a chosen tile for another candidate)
improve the set until none helps (on the sample site the greedy 3 give 5.0 mm, the swapped 3 the
exhaustive optimum, 3.7 mm).

Candidates: for every photographed step, the dotted tile under the middle of each camera's grid
(the crew finds it on the crew sheet, and a tile that is photographed ties its survey to the
cameras directly), thinned evenly to at most ``max_candidates``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..calib.network_solver import NetworkProblem, predict_network
from ..errors import PlanningError
from ..target import DominoTarget, Placement
from .prediction import DEFAULT_SIGMA_PX, joint_dot_std_by_photo_mm, pooled_rms

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from ..calib.network.data import NetworkPhoto
    from ..plan.leapfrog.result import Plan
    from ..plan.site import Site
    from ..progress import ProgressFn

#: Survey error assumed for a recommended tile: a corner measured from two walls with a tape or a
#: laser distance meter, and the heading from two corners one tile length apart.
DEFAULT_SURVEY_SIGMA_M = 0.002
DEFAULT_SURVEY_SIGMA_YAW_DEG = 0.1


@dataclass(frozen=True)
class SurveyRecommendation:
    """The tiles to survey, in the order they were chosen, and what they buy.

    Attributes:
        ids: placement ids to survey (mark ``surveyed`` with the measured ``corner_m`` / ``yaw_deg``).
        joint_dot_std_rms_mm: predicted RMS world error length over all planned dots with none, then the
            first 1, 2, ..., n of ``ids`` surveyed (len(ids) + 1 values), mm.
        sigma_m, sigma_yaw_deg: the survey error assumed.
    """

    ids: tuple[str, ...]
    joint_dot_std_rms_mm: tuple[float, ...]
    sigma_m: float
    sigma_yaw_deg: float


def mark_surveyed(
    placements: Iterable[Placement], ids: Iterable[str], sigma_m: float, sigma_yaw_deg: float
) -> tuple[Placement, ...]:
    """``placements`` with those in ``ids`` marked ``surveyed`` with the given survey sigmas."""
    ids = set(ids)
    return tuple(
        dataclasses.replace(p, surveyed=True, sigma_m=sigma_m, sigma_yaw_deg=sigma_yaw_deg) if p.id in ids else p
        for p in placements
    )


def joint_dot_std_rms_mm(
    photos: Sequence[NetworkPhoto], placements: Sequence[Placement], target: DominoTarget, sigma_px: float
) -> float:
    """Predicted RMS length of the world error (mm) over every planned dot of every photo."""
    cov = predict_network(NetworkProblem(photos=tuple(photos), placements=tuple(placements), target=target), sigma_px)
    rms = pooled_rms(joint_dot_std_by_photo_mm(photos, cov))
    return float("nan") if rms is None else rms


def _candidates(photos, placements, target: DominoTarget, max_candidates: int) -> list[str]:
    out = []
    for ph in photos:
        centre = ph.grid.points_world_m()[:, :2].mean(axis=0)
        best, best_d = None, np.inf
        for p in placements:
            if p.kind != "dotted" or (ph.step is not None and ph.step not in p.steps):
                continue
            d = float(np.linalg.norm(p.outline_world_m(target).mean(axis=0) - centre))
            if d < best_d:
                best, best_d = p.id, d
        if best is not None and best not in out:
            out.append(best)
    if len(out) > max_candidates:
        out = [out[int(round(k))] for k in np.linspace(0, len(out) - 1, max_candidates)]
    return out


def recommend_survey_points(
    photos: Sequence[NetworkPhoto],
    placements: Sequence[Placement],
    target: DominoTarget,
    n: int,
    *,
    sigma_px: float = DEFAULT_SIGMA_PX,
    sigma_m: float = DEFAULT_SURVEY_SIGMA_M,
    sigma_yaw_deg: float = DEFAULT_SURVEY_SIGMA_YAW_DEG,
    max_candidates: int | None = None,
    progress: ProgressFn | None = None,
) -> SurveyRecommendation:
    """Greedily choose ``n`` placements to survey (see the module docstring).

    Args:
        photos: planned :class:`NetworkPhoto` (planned camera as ``initial_camera``, ``grid``, ``step``).
        placements: the plan's placements (any already ``surveyed`` stay so).
        target: tile geometry.
        n: number of tiles to choose (fewer when there are fewer candidates).
        sigma_px: assumed dot localisation std, px.
        sigma_m, sigma_yaw_deg: survey error of a chosen tile.
        max_candidates: candidate tiles evaluated per round; None: 40 up to 50 photos, fewer beyond
            (each evaluation is a network covariance: 0.1 s at 50 cameras, 0.4 s at 200).
        progress: optional ``progress(done, total, message)`` callback (core.progress).
    """
    from .. import progress as progress_mod

    if n < 0:
        raise PlanningError(f"the number of tiles to survey must be 0 or more, got {n}")
    photos = [ph for ph in photos if ph.grid is not None]
    if not photos:
        raise PlanningError("no planned camera with a grid: nothing to choose survey tiles for")
    placements = tuple(placements)
    if max_candidates is None:
        max_candidates = 40 if len(photos) <= 50 else max(10, 2000 // len(photos))
    chosen: list[str] = []
    history = [joint_dot_std_rms_mm(photos, placements, target, sigma_px)]
    cands = [
        c
        for c in _candidates(photos, placements, target, max_candidates)
        if not next(p for p in placements if p.id == c).surveyed
    ]
    rounds = min(n, len(cands))
    for k in range(rounds):
        progress_mod.call(progress, k, rounds, f"choosing survey tile {k + 1} of {rounds}")
        scores = [
            (
                joint_dot_std_rms_mm(
                    photos, mark_surveyed(placements, chosen + [c], sigma_m, sigma_yaw_deg), target, sigma_px
                ),
                c,
            )
            for c in cands
            if c not in chosen
        ]
        best_std, best = min(scores)
        chosen.append(best)
        history.append(best_std)
    # greedy picks one tile at a time (the first one is judged in the anchor's frame, the rest in
    # the survey's): improve the set by single swaps until none helps
    current = history[-1] if chosen else None
    improved = bool(chosen)
    while improved:
        improved = False
        for i in range(len(chosen)):
            for c in cands:
                if c in chosen:
                    continue
                trial = chosen[:i] + [c] + chosen[i + 1 :]
                v = joint_dot_std_rms_mm(
                    photos, mark_surveyed(placements, trial, sigma_m, sigma_yaw_deg), target, sigma_px
                )
                if v < current * (1 - 1e-6):  # type: ignore[operator]  # set: the loop runs only with a choice
                    chosen, current, improved = trial, v, True
    if chosen and current < history[-1]:  # type: ignore[operator]  # chosen: current is set
        # order the final set greedily, so that the first k are the best k of it to measure
        order: list = []
        rest, curve = list(chosen), [history[0]]
        while rest:
            v, c = min(
                (
                    joint_dot_std_rms_mm(
                        photos, mark_surveyed(placements, order + [c], sigma_m, sigma_yaw_deg), target, sigma_px
                    ),
                    c,
                )
                for c in rest
            )
            order.append(c)
            rest.remove(c)
            curve.append(v)
        chosen, history = order, curve
    progress_mod.call(progress, rounds, rounds, "survey tiles chosen")
    return SurveyRecommendation(tuple(chosen), tuple(history), float(sigma_m), float(sigma_yaw_deg))


def plan_with_survey_points(
    site: Site,
    plan: Plan,
    n: int,
    *,
    sigma_px: float = DEFAULT_SIGMA_PX,
    sigma_m: float = DEFAULT_SURVEY_SIGMA_M,
    sigma_yaw_deg: float = DEFAULT_SURVEY_SIGMA_YAW_DEG,
    progress: ProgressFn | None = None,
) -> tuple[Plan, SurveyRecommendation]:
    """(plan with the recommended placements marked ``surveyed``, :class:`SurveyRecommendation`).

    Every planned photo counts, the fixed cameras' extra photos included (same ``camera_id``); the
    plan's ``predicted_world_error_mm`` becomes the error with all the recommended tiles surveyed."""
    from .leapfrog.extras import network_photos

    photos = network_photos(site, plan.photos, {c.camera_name for c in plan.extra_photos})
    rec = recommend_survey_points(
        photos,
        plan.placements,
        plan.target,
        n,
        sigma_px=sigma_px,
        sigma_m=sigma_m,
        sigma_yaw_deg=sigma_yaw_deg,
        progress=progress,
    )
    marked = mark_surveyed(plan.placements, rec.ids, sigma_m, sigma_yaw_deg)
    err = (
        rec.joint_dot_std_rms_mm[-1]
        if rec.joint_dot_std_rms_mm and np.isfinite(rec.joint_dot_std_rms_mm[-1])
        else plan.joint_dot_std_rms_mm
    )
    return dataclasses.replace(plan, placements=marked, joint_dot_std_rms_mm=err), rec
