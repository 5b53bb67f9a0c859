"""Ground truth for a planned survey: how the site really is when the crew lays the plan.

Used by the demo and the end-to-end tests: from a survey skeleton (``plan`` output) make
- the TRUE placements: each tile laid against the one it adjoins, its error relative to it
  N(0, sigma_m) in x and y and N(0, sigma_yaw_deg) in yaw, accumulating along the deployment
  (Olsen & Hoover 2001 Sec. 5); the first placement (the anchor) lies at its nominal pose;
- the TRUE cameras: the planned ones as really mounted (position and aim off by a few cm and
  degrees, the real lens: focal length, kappa1, principal point off nominal);
- the TRUE world position of every grid dot of every photo.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera_model import TsaiCamera
from ..target import DominoTarget, GridSpec, Placement, yaw_matrix
from ..transforms import rotvec_to_matrix
from .views import rng_from


def _relative_pose(child: Placement, parent: Placement) -> tuple[np.ndarray, float]:
    """Nominal pose of ``child`` in ``parent``'s tile frame: (xy (2,), yaw_deg)."""
    d = np.asarray(child.corner_m) - np.asarray(parent.corner_m)
    return d @ yaw_matrix(parent.yaw_deg), child.yaw_deg - parent.yaw_deg


def true_placements(placements: tuple[Placement, ...] | list[Placement], rng, *, sigma_m: float | None = None,
                    sigma_yaw_deg: float | None = None) -> tuple[Placement, ...]:
    """The placements as laid on site (same ids, true ``corner_m`` / ``yaw_deg``).

    Each placement's parent is the first placement it ``adjoins`` that was laid before it; a
    placement with no parent lies at its nominal pose. ``sigma_m`` / ``sigma_yaw_deg`` default to
    each placement's own prior (``sigma_m``, ``sigma_yaw_deg``), else 1.2 mm / 0.05 deg.
    """
    rng = rng_from(rng)
    by_id = {p.id: p for p in placements}
    true: dict[str, Placement] = {}
    pending = list(placements)
    while pending:
        progressed = False
        for p in list(pending):
            parents = [a for a in p.adjoins if a in by_id]
            laid = [a for a in parents if a in true]
            if parents and not laid:
                continue
            if not laid:
                true[p.id] = p
            else:
                parent_nom, parent_true = by_id[laid[0]], true[laid[0]]
                rel_xy, rel_yaw = _relative_pose(p, parent_nom)
                s = sigma_m if sigma_m is not None else (p.sigma_m or 0.0012)
                sy = sigma_yaw_deg if sigma_yaw_deg is not None else (p.sigma_yaw_deg or 0.05)
                corner = (np.asarray(parent_true.corner_m) + yaw_matrix(parent_true.yaw_deg) @ rel_xy
                          + rng.normal(0.0, s, 2))
                yaw = parent_true.yaw_deg + rel_yaw + rng.normal(0.0, sy)
                true[p.id] = Placement(p.id, p.kind, tuple(corner), float(yaw), p.steps, p.adjoins, p.surveyed,
                                       p.sigma_m, p.sigma_yaw_deg)
            pending.remove(p)
            progressed = True
        if not progressed:      # a cycle of adjoins with nothing laid first: lay one at nominal
            true[pending[0].id] = pending[0]
            pending.pop(0)
    return tuple(true[p.id] for p in placements)


def true_camera(planned: TsaiCamera, rng, *, position_sigma_m: float = 0.03, aim_sigma_deg: float = 1.0,
                f_rel_std: float = 0.02, kappa1_range_per_mm2=(0.001, 0.006), pp_std_px: float = 3.0) -> TsaiCamera:
    """The planned camera as really mounted, with its real lens."""
    rng = rng_from(rng)
    dR = rotvec_to_matrix(np.radians(rng.normal(0.0, aim_sigma_deg, 3)))
    R = dR @ planned.R_cam_world
    c = planned.position_m + rng.normal(0.0, position_sigma_m, 3)
    cx, cy = planned.principal_point_px
    return planned.replace(R_cam_world=R, t_cam_world_m=-R @ c,
                           f_mm=planned.f_mm * (1.0 + rng.normal(0.0, f_rel_std)),
                           kappa1_per_mm2=float(rng.uniform(*kappa1_range_per_mm2)),
                           principal_point_px=(cx + rng.normal(0.0, pp_std_px), cy + rng.normal(0.0, pp_std_px)))


def true_grid_points_m(grid: GridSpec, step: int | None, nominal: tuple[Placement, ...],
                       true: tuple[Placement, ...], target: DominoTarget) -> np.ndarray:
    """(rows*cols, 3) TRUE world positions of a photo's grid dots: each dot moves with its tile."""
    P = grid.points_world_m()
    if step is None or not nominal:
        return P
    true_by_id = {p.id: p for p in true}
    out = P.copy()
    for d, xy in enumerate(P[:, :2]):
        owners = [p for p in nominal if step in p.steps and p.kind == "dotted" and p.contains_xy(target, xy[None])[0]]
        if not owners:
            raise ValueError(f"grid dot {d} at {xy} lies on no dotted placement of step {step}")
        nom = owners[0]
        local = (xy - np.asarray(nom.corner_m)) @ yaw_matrix(nom.yaw_deg)
        out[d, :2] = true_by_id[nom.id].local_to_world_m(local[None])[0]
    return out


@dataclass(frozen=True, eq=False)
class SurveyTruth:
    """The truth of a planned survey: placements, cameras and dot positions as they really are."""

    placements: tuple[Placement, ...]
    cameras: dict                  # name -> TsaiCamera
    dots_world_m: dict             # name -> (rows*cols, 3)


def survey_truth(survey, planned_cameras: dict, rng, **camera_kw) -> SurveyTruth:
    """Truth for ``survey`` (core.survey_io.Survey) whose planned cameras are ``planned_cameras``."""
    rng = rng_from(rng)
    placements = true_placements(survey.placements, rng)
    cams = {c.name: true_camera(planned_cameras[c.name], rng, **camera_kw) for c in survey.cameras}
    dots = {c.name: true_grid_points_m(c.grid, c.step, survey.placements, placements, survey.target)
            for c in survey.cameras if c.grid is not None}
    return SurveyTruth(placements, cams, dots)
