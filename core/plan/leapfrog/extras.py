"""Extra photos for fixed cameras, and the plan's predicted world error.

A mounted camera does not move between leapfrog steps. In every further step in which it sees a
complete, unambiguous grid (the rule of the main photo: every dot of the grid in view with the
margin, no other dot of the step in view, walls occluding) it can take another photo; the survey
names it ``<camera>.sNN`` with ``camera_id`` the camera's name and ``fixed_pose: true``, so the
solver ties the steps together in one camera frame (the camera becomes a bridge that no tile chain
can match). :func:`with_extra_photos` adds them where they lower the predicted world error of the
main photos.

The predicted world error is the RMS length of the floor error over every planned dot of every
photo, from the joint network covariance of the plan alone (Pedersini et al. 1999, Eq. 10 / A.5;
:func:`core.calib.network_solver.predict_network`) with the default dot localisation sigma.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from ...errors import DominoError
from ..layout import Lattice, LatticeMap
from .candidates import _grid_quality
from .result import Plan, PlannedPhoto, PlanStep, extra_photo_name

if TYPE_CHECKING:
    from collections.abc import Collection, Iterable, Sequence

    from ...plan.leapfrog.transitions import _Planner
    from ...plan.site import Site
    from ...target import Placement


def extra_photo_candidates(
    pl: _Planner, plan: Plan, views: dict, lattice: Lattice, lmap: LatticeMap, site: Site
) -> list:
    """Every (camera, step) other than its main photo's where the step's floor shows the camera a
    complete grid, as :class:`PlannedPhoto` ``<camera>.sNN`` (``pl`` is the planner that made ``plan``)."""
    from .planner import grid_spec

    main = {c.name: c for c in plan.cameras}
    out = []
    for k, st in enumerate(pl.steps):
        for name, pc in main.items():
            if pc.step == k:
                continue
            grid = pl.photo_grid(views[name], st.tiles)
            if grid is None:
                continue
            q = _grid_quality(views[name], grid)
            out.append(
                PlannedPhoto(
                    extra_photo_name(name, k),
                    k,
                    grid_spec(lattice, lmap, grid),
                    float(q),
                    pc.position_hint_m,
                    camera=name,
                )
            )
    return out


def network_photos(site: Site, photos: Iterable[PlannedPhoto], fixed: Collection[str] = frozenset()) -> list:
    """:class:`NetworkPhoto` of planned photos (planned camera as the initial camera); photos of the
    cameras in ``fixed`` share one ``camera_id`` (and one pose, where the solver models it)."""
    from ...calib.network_solver import NetworkPhoto

    has_fixed = "fixed_pose" in {f.name for f in dataclasses.fields(NetworkPhoto)}
    out = []
    for c in photos:
        sc = site.camera(c.camera_name)
        kw: dict[str, Any] = {}
        if has_fixed and c.camera_name in fixed:
            kw["fixed_pose"] = True
        out.append(
            NetworkPhoto(
                name=c.name,
                initial_camera=sc.to_camera(),
                grid=c.grid,
                step=c.step,
                camera_id=c.camera_name,
                focal_length_mm=sc.focal_length_mm,
                **kw,
            )
        )
    return out


def predicted_errors_mm(
    site: Site,
    plan: Plan,
    photos: Iterable[PlannedPhoto],
    placements: Sequence[Placement] | None = None,
    sigma_px: float | None = None,
) -> tuple[float | None, float | None]:
    """(pooled RMS world error over every photo's dots, the same over the main photos only), mm."""
    from ...calib.network_solver import NetworkProblem, predict_network
    from ..prediction import DEFAULT_SIGMA_PX, joint_dot_std_by_photo_mm, pooled_rms

    fixed = {c.camera_name for c in photos if c.is_extra}
    nphotos = network_photos(site, photos, fixed)
    problem = NetworkProblem(
        photos=tuple(nphotos),
        placements=tuple(plan.placements if placements is None else placements),
        target=plan.target,
    )
    cov = predict_network(problem, DEFAULT_SIGMA_PX if sigma_px is None else sigma_px)
    per = joint_dot_std_by_photo_mm(nphotos, cov)
    main = [p for p, c in zip(per, photos) if not c.is_extra]
    return pooled_rms(per), pooled_rms(main)


def with_extra_photos(
    site: Site, plan: Plan, extras: list, *, decide: bool = True, predicted_without_mm: float | None = None
) -> tuple[Plan, dict]:
    """The plan with ``extras`` added (step ``cameras`` list the cameras taking them), where they lower
    the predicted world error of the main photos (``decide``), and its predicted world error.

    ``predicted_without_mm``: the predicted world error of ``plan``'s photos (mm, every one a main
    photo), when the caller predicted it already (the planner's ranking did); None: predicted here.

    Returns:
        (plan, info): ``info`` has ``predicted_without_mm`` (main photos only), ``predicted_with_mm``
        (main photos' dots with the extra photos in the network), ``extra_photos`` (how many were
        kept), ``extra_candidates`` and ``extra_candidate_names`` (every possible extra photo).
    """
    info: dict = {
        "extra_photos": 0,
        "extra_candidates": len(extras),
        "extra_candidate_names": [c.name for c in extras],
    }
    if not plan.cameras:
        return plan, info
    if predicted_without_mm is not None and not any(c.is_extra for c in plan.cameras):
        all_wo = main_wo = float(predicted_without_mm)
    else:
        try:
            all_wo, main_wo = predicted_errors_mm(site, plan, list(plan.cameras))
        except DominoError as exc:  # a prediction failure must not lose the plan
            info["prediction_error"] = str(exc)
            return plan, info
    info["predicted_without_mm"] = main_wo
    keep = False
    if extras:
        photos = list(plan.cameras) + list(extras)
        try:
            all_w, main_w = predicted_errors_mm(site, plan, photos)
        except DominoError as exc:
            info["prediction_error"] = str(exc)
            all_w = main_w = None
        info["predicted_with_mm"] = main_w
        keep = main_w is not None and (not decide or (main_wo is not None and main_w < main_wo * (1 - 1e-6)))
    if not keep:
        return dataclasses.replace(plan, joint_dot_std_rms_mm=all_wo), info
    by_step: dict[int, list[str]] = {}
    for c in extras:
        by_step.setdefault(c.step, []).append(c.camera_name)
    steps = tuple(
        PlanStep(
            s.step,
            s.placements,
            s.moves,
            tuple(s.cameras) + tuple(n for n in sorted(by_step.get(s.step, ())) if n not in s.cameras),
        )
        for s in plan.steps
    )
    info["extra_photos"] = len(extras)
    return dataclasses.replace(plan, steps=steps, extra_photos=tuple(extras), joint_dot_std_rms_mm=all_w), info
