"""Ground truth for a planned survey: how the site really is when the crew lays the plan.

Used by the demo and the end-to-end tests: from a survey skeleton (``plan`` output) make
- the TRUE placements: each tile laid against the one(s) it adjoins, its error relative to each
  N(0, sigma_m) in x and y and N(0, sigma_yaw_deg) in yaw, accumulating along the deployment
  (Olsen & Hoover 2001 Sec. 5); the first placement lies at its nominal pose;
- the survey as measured: surveyed tiles carry their true pose plus the survey error;
- the TRUE cameras: the planned ones as really mounted (position and aim off by a few cm and
  degrees, the real lens: focal length, kappa1, principal point off nominal);
- the TRUE world position of every grid dot of every photo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.cluster.hierarchy import DisjointSet

from ...geometry.camera_model import TsaiCamera
from ...geometry.transforms import rotvec_to_matrix
from ...target import DominoTarget, GridSpec, Placement, yaw_matrix
from .views import rng_from

if TYPE_CHECKING:
    from collections.abc import Sequence
    from typing import Any

    from ...hints import Seed
    from ...io.survey import Survey


def true_placements(
    placements: tuple[Placement, ...] | list[Placement],
    rng: Seed,
    *,
    sigma_m: float | None = None,
    sigma_yaw_deg: float | None = None,
) -> tuple[Placement, ...]:
    """The placements as laid on site (same ids, true ``corner_m`` / ``yaw_deg``).

    Every ``adjoins`` edge says: the placement's pose relative to the adjoined one is the nominal
    relative pose, off by N(0, sigma) in world x and y and N(0, sigma_yaw) in yaw (the laying
    error the joint solver assumes; a surveyed placement is laid like any other, its own sigmas
    being its survey error: see :func:`survey_as_measured`). A tile laid against two tiles is
    tied to both, so the errors of all edges are drawn independently and the poses are their
    least-squares consensus (a sample of the Gaussian Markov field of the laying priors,
    linearised in yaw). The first placement of every group of connected placements is laid at
    its nominal pose: the plan's frame is the world frame. ``sigma_m`` / ``sigma_yaw_deg``
    override the placements' own (default 1.2 mm, 0.05 deg).
    """
    rng = rng_from(rng)
    pl = list(placements)
    idx = {p.id: i for i, p in enumerate(pl)}
    n = len(pl)
    rows, rhs = [], []

    def add(coeffs: dict, sigma: float, noise: bool = True) -> None:
        row = np.zeros(3 * n)
        for k, v in coeffs.items():
            row[k] = v
        rows.append(row / sigma)
        rhs.append(rng.normal(0.0, 1.0) if noise else 0.0)

    for p in pl:
        c = idx[p.id]
        # docs/file_format.md: a surveyed placement's sigmas are its survey error; it is laid with the default
        own_m = None if p.surveyed else p.sigma_m
        own_yaw = None if p.surveyed else p.sigma_yaw_deg
        s = sigma_m if sigma_m is not None else (own_m or 0.0012)
        sy = np.radians(sigma_yaw_deg if sigma_yaw_deg is not None else (own_yaw or 0.05))
        for a in p.adjoins:
            if a not in idx:
                continue
            q = pl[idx[a]]
            j = idx[a]
            # d(corner_c) - d(corner_q) - dR(yaw_q)/dyaw (corner_c - corner_q)_nominal d(yaw_q) = e_xy
            rel = np.asarray(p.corner_m) - np.asarray(q.corner_m)
            perp = np.array([-rel[1], rel[0]])
            for axis in (0, 1):
                add({3 * c + axis: 1.0, 3 * j + axis: -1.0, 3 * j + 2: -perp[axis]}, s)
            add({3 * c + 2: 1.0, 3 * j + 2: -1.0}, sy)
    # the first placement of every connected group lies at its nominal pose
    sets = DisjointSet(range(n))
    for p in pl:
        for a in p.adjoins:
            if a in idx:
                sets.merge(idx[p.id], idx[a])
    anchored = set()
    for p in pl:
        r = sets[idx[p.id]]
        if r not in anchored:
            anchored.add(r)
            for k in range(3):
                add({3 * idx[p.id] + k: 1.0}, 1e-9, noise=False)
    d = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0].reshape(n, 3)
    return tuple(
        Placement(
            p.id,
            p.kind,
            tuple(np.asarray(p.corner_m) + d[i, :2]),
            float(p.yaw_deg + np.degrees(d[i, 2])),
            p.steps,
            p.adjoins,
            p.surveyed,
            p.sigma_m,
            p.sigma_yaw_deg,
        )
        for i, p in enumerate(pl)
    )


def survey_as_measured(
    planned: tuple[Placement, ...] | list[Placement], true: tuple[Placement, ...], rng: Seed
) -> tuple[Placement, ...]:
    """The placements as the crew writes them into survey.json: the plan's pose for every tile,
    except that a ``surveyed`` one carries its measured pose, the true one off by N(0, sigma_m) in
    x and y and N(0, sigma_yaw_deg) in yaw (its own sigmas; default 2 mm, 0.1 deg)."""
    rng = rng_from(rng)
    true_by_id = {p.id: p for p in true}
    out = []
    for p in planned:
        if p.surveyed:
            t = true_by_id[p.id]
            corner = np.asarray(t.corner_m) + rng.normal(0.0, p.sigma_m or 0.002, 2)
            yaw = t.yaw_deg + rng.normal(0.0, p.sigma_yaw_deg or 0.1)
            p = Placement(p.id, p.kind, tuple(corner), float(yaw), p.steps, p.adjoins, True, p.sigma_m, p.sigma_yaw_deg)
        out.append(p)
    return tuple(out)


def true_camera(
    planned: TsaiCamera,
    rng: Seed,
    *,
    position_sigma_m: float = 0.03,
    aim_sigma_deg: float = 1.0,
    f_rel_std: float = 0.02,
    kappa1_range_per_mm2: tuple[float, float] = (0.001, 0.006),
    pp_std_px: float = 3.0,
) -> TsaiCamera:
    """The planned camera as really mounted, with its real lens."""
    rng = rng_from(rng)
    dR = rotvec_to_matrix(np.radians(rng.normal(0.0, aim_sigma_deg, 3)))
    R = dR @ planned.R_cam_world
    c = planned.position_m + rng.normal(0.0, position_sigma_m, 3)
    cx, cy = planned.principal_point_px
    return planned.replace(
        R_cam_world=R,
        t_cam_world_m=-R @ c,
        f_mm=planned.f_mm * (1.0 + rng.normal(0.0, f_rel_std)),
        kappa1_per_mm2=float(rng.uniform(*kappa1_range_per_mm2)),
        principal_point_px=(cx + rng.normal(0.0, pp_std_px), cy + rng.normal(0.0, pp_std_px)),
    )


def true_grid_points_m(
    grid: GridSpec, step: int | None, nominal: tuple[Placement, ...], true: tuple[Placement, ...], target: DominoTarget
) -> np.ndarray:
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
    cameras: dict  # name -> TsaiCamera
    dots_world_m: dict  # name -> (rows*cols, 3)
    surveyed_placements: tuple[Placement, ...] = ()  # survey.json's placements: measured poses of surveyed tiles


def survey_truth(survey: Survey, planned_cameras: dict, rng: Seed, **camera_kw: Any) -> SurveyTruth:
    """Truth for ``survey`` (core.io.survey.Survey) whose planned cameras are ``planned_cameras``
    (by photo name; a fixed camera's further photo may be found by its ``camera_id``). The photos of
    one ``camera_id`` with ``fixed_pose`` share one true camera (one mounting, one lens); a survey
    without them draws exactly as before."""
    rng = rng_from(rng)
    placements = true_placements(survey.placements, rng)
    measured = survey_as_measured(survey.placements, placements, rng)
    cams = {}
    # camera_id -> the true camera of a fixed camera (its photos share one mounting)
    mounted: dict[str, TsaiCamera] = {}
    for c in survey.photos:
        key = c.camera_id if c.fixed_pose and c.camera_id else None
        if key is not None and key in mounted:
            cams[c.name] = mounted[key]
            continue
        planned = planned_cameras[c.name] if c.name in planned_cameras else planned_cameras[c.camera_id]
        cams[c.name] = true_camera(planned, rng, **camera_kw)
        if key is not None:
            mounted[key] = cams[c.name]
    dots = {
        c.name: true_grid_points_m(c.grid, c.step, survey.placements, placements, survey.target)
        for c in survey.photos
        if c.grid is not None
    }
    return SurveyTruth(placements, cams, dots, measured)


def render_step_photo(
    camera: TsaiCamera,
    placements_true: Sequence[Placement],
    target: DominoTarget,
    *,
    rng: Seed,
    noise_sigma: float = 0.008,
    blur_sigma_px: float = 0.7,
    floor_seed: int = 0,
    supersample: int = 6,
) -> np.ndarray:
    """A uint8 grey photo of the tiles on the floor during one step, through ``camera``
    (the numpy renderer of :mod:`core.sim.synthetic.images`, a fast stand-in for the Cycles photos
    of the demo: textured floor, dark boards, white square dots, blur, sensor noise and the
    camera's kappa1 distortion).

    Args:
        camera: the TRUE camera (its image size sets the photo size).
        placements_true: the placements lying on the floor in that step, at their TRUE poses.
        target: tile geometry (dot size, tile sizes).
        rng: seed or Generator (render jitter and noise).
        noise_sigma, blur_sigma_px: sensor noise (intensity units) and optical blur (px).
        floor_seed: seed of the floor texture (one floor for every photo of a site).
    """
    from .images import FloorScene, degrade_image, render_floor

    rng = rng_from(rng)
    pl = list(placements_true)
    boards = np.array([p.outline_world_m(target) for p in pl], dtype=float).reshape(-1, 4, 2)
    dots = [p.local_to_world_m(c) for p in pl for c in target.dot_corners_local_m(p.kind)]
    dots = np.array(dots, dtype=float).reshape(-1, 4, 2)
    scene = FloorScene(dots_m=dots, boards_m=boards, floor_seed=int(floor_seed))
    radiance = render_floor(camera, scene, rng=rng, supersample=supersample)
    return degrade_image(radiance, rng=rng, blur_sigma_px=blur_sigma_px, noise_sigma=noise_sigma)
