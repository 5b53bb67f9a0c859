"""Image <-> world correspondences for one photo: the finder's dot order vs. the survey's grid.

The grid finder returns ``rows * cols`` dots row-major in *its* grid order, which may differ from
the survey's (r, c) by a symmetry of the grid: rows reversed, columns reversed, both (180 degrees)
and, for square grids, the transposes (8 candidates in all, the dihedral group). Olsen & Hoover
2001 (Sec. 4) ask the user for the world coordinates of the grid's left-most dot; we decide
automatically where geometry can:

1. each candidate assignment is solved with Tsai's method (:func:`core.calib.tsai.calibrate_coplanar`,
   a single start); candidates that fit much worse than the best are dropped (for square grids
   whose two pitches differ, the transposes cannot be imaged by a camera with square pixels);
2. *mirrored* assignments are rejected: they solve to a camera below the floor (the mirror
   image of the true camera in the target plane), or behind the points;
3. the remaining *proper* candidates are the 180-degree twins (4 rotations for a square grid
   with equal pitches): their cameras sit at positions rotated about the grid's centre, and the
   survey's ``position_hint_m`` (nearest camera position) or ``leftmost_dot`` [r, c] (the dot
   left-most in the image, the paper's convention) picks one. When neither decides,
   :class:`AmbiguityError` names every candidate camera position in metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import AmbiguityError, CalibrationError, DegenerateViewError
from ..target import GridSpec
from .tsai import TsaiOptions, calibrate_coplanar

#: A candidate fitting worse than ``max(FIT_RATIO * best_rms, best_rms + FIT_MARGIN_PX)`` is dropped.
FIT_RATIO = 3.0
FIT_MARGIN_PX = 1.0
#: The nearest candidate must be nearer than this fraction of the next one's distance to the hint.
HINT_RATIO = 0.75
#: The leftmost dot must be left of its twin's position by at least this many pixels.
LEFTMOST_MARGIN_PX = 1.0


@dataclass(frozen=True, eq=False)
class Correspondences:
    """Correspondences of one photo, ready for :func:`core.calib.tsai.calibrate_coplanar`.

    Attributes:
        points_world_m: (M, 3) world points, metres (only dots that were found).
        points_px: (M, 2) their pixels.
        grid_rc: (M, 2) survey grid indices (r, c) of each point; -1 when the world points were
            given directly.
        finder_idx: (M,) index of each point in the finder's (or the given) list.
        ordering: how the finder's order maps to the survey's, e.g. ``"rotated 180 degrees"``.
        decided_by: ``"given"``, ``"unique"``, ``"position_hint"`` or ``"leftmost_dot"``.
        candidate_positions_m: {ordering: camera position (3,) m} of every proper candidate.
        camera_position_m: (3,) quick camera position of the chosen ordering (None when given).
    """

    points_world_m: np.ndarray
    points_px: np.ndarray
    grid_rc: np.ndarray
    finder_idx: np.ndarray
    ordering: str
    decided_by: str
    candidate_positions_m: dict
    camera_position_m: np.ndarray | None


def _as_points(points_px, n_expected: int | None) -> np.ndarray:
    uv = np.asarray(points_px, dtype=float)
    uv = uv.reshape(-1, 2) if uv.size % 2 == 0 else uv  # (N, 1, 2) from OpenCV 4.x
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"points_px must be (N, 2), got shape {np.shape(points_px)}")
    if n_expected is not None and len(uv) != n_expected:
        raise ValueError(
            f"points_px has {len(uv)} points but the grid has {n_expected} (rows * cols); "
            "pass the finder's points in its row-major order, NaN for dots not found"
        )
    return uv


def direct_correspondences(points_world_m: np.ndarray, points_px: np.ndarray) -> Correspondences:
    """Correspondences given point by point (survey ``points_world_m``): no ambiguity.

    Rows with a NaN in either array are dropped.
    """
    P = np.asarray(points_world_m, dtype=float).reshape(-1, 3)
    uv = _as_points(points_px, len(P))
    keep = np.flatnonzero(np.all(np.isfinite(P), axis=1) & np.all(np.isfinite(uv), axis=1))
    return Correspondences(
        points_world_m=P[keep],
        points_px=uv[keep],
        grid_rc=np.full((len(keep), 2), -1),
        finder_idx=keep,
        ordering="given",
        decided_by="given",
        candidate_positions_m={},
        camera_position_m=None,
    )


def grid_symmetries(rows: int, cols: int) -> list[tuple[str, np.ndarray]]:
    """Candidate maps finder (i, j) -> survey (r, c) for a rows x cols grid.

    Returns:
        list of (name, (rows*cols, 2) survey (r, c) of each finder index, row-major over (i, j)).
        4 candidates, 8 when rows == cols.
    """
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    i, j = i.ravel(), j.ravel()
    R, C = rows - 1, cols - 1
    out = [
        ("as surveyed", np.column_stack([i, j])),
        ("rows reversed", np.column_stack([R - i, j])),
        ("columns reversed", np.column_stack([i, C - j])),
        ("rotated 180 degrees", np.column_stack([R - i, C - j])),
    ]
    if rows == cols:
        out += [
            ("transposed", np.column_stack([j, i])),
            ("transposed, rows reversed", np.column_stack([R - j, i])),
            ("transposed, columns reversed", np.column_stack([j, C - i])),
            ("transposed, rotated 180 degrees", np.column_stack([R - j, C - i])),
        ]
    return out


def _fmt(p) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in p) + ") m"


def resolve_grid_correspondences(
    grid: GridSpec,
    points_px: np.ndarray,
    *,
    image_size_wh,
    pixel_size_mm,
    f_guess_mm: float | None = None,
    principal_point_px=None,
    position_hint_m=None,
    leftmost_dot_rc=None,
    floor_z_m: float = 0.0,
) -> Correspondences:
    """World points for the finder's dots, resolving the grid's symmetric ambiguity.

    Args:
        grid: the survey's grid (world XY of dot (r, c) = origin + r row_step + c col_step).
        points_px: (rows*cols, 2) finder output, row-major in the finder's grid order; NaN rows
            (dots not found) are dropped.
        image_size_wh: (W, H) px.
        pixel_size_mm: (dx', dy) mm.
        f_guess_mm: nominal focal length (helps the quick solves).
        principal_point_px: (Cx, Cy) px; default the image centre.
        position_hint_m: rough camera position (3,) m: the nearest candidate wins.
        leftmost_dot_rc: survey (r, c) of the dot left-most in the image (Olsen & Hoover).
        floor_z_m: height of the target plane; cameras must be above it.

    Returns:
        :class:`Correspondences`.

    Raises:
        DegenerateViewError: too few dots found, or no assignment gives a camera above the floor.
        AmbiguityError: several proper candidates and neither hint decides (names them all), or
            the two hints disagree.
    """
    uv_all = _as_points(points_px, grid.n_points)
    found = np.flatnonzero(np.all(np.isfinite(uv_all), axis=1))
    if len(found) < 5:
        raise DegenerateViewError(f"only {len(found)} of {grid.n_points} dots were found: need at least a 3x3 grid")
    uv = uv_all[found]
    world_rc = grid.points_world_m()
    world_rc[:, 2] = floor_z_m
    opts = TsaiOptions(
        f_guess_mm=f_guess_mm,
        principal_point_px=principal_point_px,
        multistart=False,
        max_nfev=60,
        sigma_px=1.0,
        check_outliers=False,
        max_rms_px=np.inf,
        max_rel_std_f=np.inf,
        f_prior_std_mm=None if f_guess_mm is None else 0.5 * f_guess_mm,
    )
    solved = []  # (name, rc (M, 2), position, rms)
    errors = []
    for name, rc_all in grid_symmetries(grid.rows, grid.cols):
        rc = rc_all[found]
        P = world_rc[rc[:, 0] * grid.cols + rc[:, 1]]
        try:
            res = calibrate_coplanar(P, uv, image_size_wh=image_size_wh, pixel_size_mm=pixel_size_mm, options=opts)
        except CalibrationError as e:
            errors.append(f"{name}: {e}")
            continue
        solved.append((name, rc, res.camera.position_m, res.rms_px))
    if not solved:
        raise DegenerateViewError("no assignment of the grid could be solved: " + "; ".join(errors[:2]))
    best_rms = min(s[3] for s in solved)
    limit = max(FIT_RATIO * best_rms, best_rms + FIT_MARGIN_PX)
    fitting = [s for s in solved if s[3] <= limit]
    proper = [s for s in fitting if s[2][2] > floor_z_m]
    if not proper:
        raise DegenerateViewError(
            "every assignment of the grid puts the camera below the floor: the survey's grid is mirrored "
            "relative to the world (check row_step_m / col_step_m) or the image is flipped"
        )
    positions = {s[0]: s[2] for s in proper}

    def pick(cands, decided_by):
        name, rc, pos, _ = cands
        keep_idx = found
        P = world_rc[rc[:, 0] * grid.cols + rc[:, 1]]
        return Correspondences(
            points_world_m=P,
            points_px=uv,
            grid_rc=rc,
            finder_idx=keep_idx,
            ordering=name,
            decided_by=decided_by,
            candidate_positions_m=positions,
            camera_position_m=pos,
        )

    if len(proper) == 1:
        return pick(proper[0], "unique")

    by_hint = by_left = None
    if position_hint_m is not None:
        h = np.asarray(position_hint_m, dtype=float).reshape(3)
        d = np.array([np.linalg.norm(s[2] - h) for s in proper])
        order = np.argsort(d)
        if d[order[0]] < HINT_RATIO * d[order[1]]:
            by_hint = proper[order[0]]
    if leftmost_dot_rc is not None:
        r0, c0 = (int(v) for v in leftmost_dot_rc)
        if not (0 <= r0 < grid.rows and 0 <= c0 < grid.cols):
            raise ValueError(f"leftmost_dot {leftmost_dot_rc} is outside the {grid.rows}x{grid.cols} grid")
        u_of = []
        for s in proper:
            hit = np.flatnonzero((s[1][:, 0] == r0) & (s[1][:, 1] == c0))
            u_of.append(uv[hit[0], 0] if hit.size else np.inf)
        u_of = np.array(u_of)
        order = np.argsort(u_of)
        if np.isfinite(u_of[order[0]]) and u_of[order[1]] - u_of[order[0]] > LEFTMOST_MARGIN_PX:
            by_left = proper[order[0]]
    if by_hint is not None and by_left is not None and by_hint[0] != by_left[0]:
        raise AmbiguityError(
            f"position_hint_m puts the camera at {_fmt(by_hint[2])} ({by_hint[0]}) but leftmost_dot "
            f"{list(leftmost_dot_rc)} at {_fmt(by_left[2])} ({by_left[0]}): fix one of them"
        )
    if by_hint is not None:
        return pick(by_hint, "position_hint")
    if by_left is not None:
        return pick(by_left, "leftmost_dot")
    listing = " or ".join(f"{_fmt(s[2])} ({s[0]})" for s in proper)
    pos = np.array([s[2] for s in proper])
    span = float(np.max(np.linalg.norm(pos[:, None] - pos[None], axis=-1)))
    height = float(np.min(pos[:, 2]) - floor_z_m)
    if span < 0.2 * max(height, 1e-9):
        raise AmbiguityError(
            f"the grid's symmetry leaves {len(proper)} solutions with the camera at nearly the same place, "
            f"turned about the vertical: {listing}; a position hint cannot tell them apart (the camera looks "
            "almost straight down): give leftmost_dot [r, c] (the dot left-most in the photo)"
        )
    raise AmbiguityError(
        f"the grid's symmetry leaves {len(proper)} camera positions: {listing}; give position_hint_m "
        "(a rough camera position, metres off is fine) or leftmost_dot [r, c] (the dot left-most in the photo)"
    )
