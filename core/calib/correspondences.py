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
from typing import TYPE_CHECKING

import numpy as np

from ..errors import AmbiguityError, CalibrationError, DegenerateViewError
from ..target import GridSpec
from .tsai import TsaiOptions, calibrate_coplanar

if TYPE_CHECKING:
    from ..geometry.camera_model import TsaiCamera
    from ..hints import ArrayLike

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


@dataclass(frozen=True, eq=False)
class GridCandidate:
    """One proper labelling of a photo's found dots (a symmetry of the grid) and its quick camera.

    Attributes:
        ordering: the symmetry's name (:func:`grid_symmetries`).
        grid_rc: (M, 2) survey (r, c) of each found dot.
        points_world_m: (M, 3) their positions in the grid's frame (the world, or the board's).
        camera: the quick single-start Tsai camera of this labelling (relative to that frame).
        rms_px: its fit.
    """

    ordering: str
    grid_rc: np.ndarray
    points_world_m: np.ndarray
    camera: TsaiCamera
    rms_px: float

    @property
    def position_m(self) -> np.ndarray:
        return self.camera.position_m


@dataclass(frozen=True, eq=False)
class GridCandidates:
    """Every proper labelling of one photo's found dots (:func:`grid_candidates`).

    Attributes:
        points_px: (M, 2) the found dots, in the finder's order.
        finder_idx: (M,) their indices in the finder's list.
        candidates: the proper labellings (fitting, camera above the plane), best fit first
            among equals in :func:`grid_symmetries` order.
    """

    points_px: np.ndarray
    finder_idx: np.ndarray
    candidates: tuple[GridCandidate, ...]

    @property
    def positions_m(self) -> dict:
        return {c.ordering: c.position_m for c in self.candidates}

    def correspondences(self, k: int, decided_by: str) -> Correspondences:
        """The :class:`Correspondences` of candidate ``k``."""
        c = self.candidates[k]
        return Correspondences(
            points_world_m=c.points_world_m,
            points_px=self.points_px,
            grid_rc=c.grid_rc,
            finder_idx=self.finder_idx,
            ordering=c.ordering,
            decided_by=decided_by,
            candidate_positions_m=self.positions_m,
            camera_position_m=c.position_m,
        )


def grid_candidates(
    grid: GridSpec,
    points_px: np.ndarray,
    *,
    image_size_wh: tuple[int, int],
    pixel_size_mm: tuple[float, float],
    focal_length_mm: float | None = None,
    principal_point_px: tuple[float, float] | None = None,
    floor_z_m: float = 0.0,
) -> GridCandidates:
    """The proper labellings of the finder's dots (steps 1-2 of the module docstring).

    Args: as :func:`resolve_grid_correspondences`.

    Raises:
        DegenerateViewError: too few dots found, or no assignment gives a camera above the plane.
    """
    uv_all = _as_points(points_px, grid.n_points)
    found = np.flatnonzero(np.all(np.isfinite(uv_all), axis=1))
    if len(found) < 5:
        raise DegenerateViewError(f"only {len(found)} of {grid.n_points} dots were found: need at least a 3x3 grid")
    uv = uv_all[found]
    world_rc = grid.points_world_m()
    world_rc[:, 2] = floor_z_m
    opts = TsaiOptions(
        focal_length_mm=focal_length_mm,
        principal_point_px=principal_point_px,
        multistart=False,
        max_nfev=60,
        sigma_px=1.0,
        check_outliers=False,
        max_rms_px=np.inf,
        max_rel_std_f=np.inf,
        focal_prior_std_mm=None if focal_length_mm is None else 0.5 * focal_length_mm,
    )
    solved = []
    errors = []
    for name, rc_all in grid_symmetries(grid.rows, grid.cols):
        rc = rc_all[found]
        P = world_rc[rc[:, 0] * grid.cols + rc[:, 1]]
        try:
            res = calibrate_coplanar(P, uv, image_size_wh=image_size_wh, pixel_size_mm=pixel_size_mm, options=opts)
        except CalibrationError as e:
            errors.append(f"{name}: {e}")
            continue
        solved.append(GridCandidate(name, rc, P, res.camera, float(res.rms_px)))
    if not solved:
        raise DegenerateViewError("no assignment of the grid could be solved: " + "; ".join(errors[:2]))
    best_rms = min(s.rms_px for s in solved)
    limit = max(FIT_RATIO * best_rms, best_rms + FIT_MARGIN_PX)
    proper = [s for s in solved if s.rms_px <= limit and s.position_m[2] > floor_z_m]
    if not proper:
        raise DegenerateViewError(
            "every assignment of the grid puts the camera below the floor: the survey's grid is mirrored "
            "relative to the world (check row_step_m / col_step_m) or the image is flipped"
        )
    return GridCandidates(uv, found, tuple(proper))


def choose_by_hints(
    cands: GridCandidates,
    *,
    position_hint_m: ArrayLike | None = None,
    leftmost_dot_rc: tuple[int, int] | None = None,
    grid: GridSpec | None = None,
) -> tuple[int | None, str | None]:
    """The candidate the hints pick: (index, ``"unique"`` / ``"position_hint"`` / ``"leftmost_dot"``),
    or (None, None) when they do not decide.

    Raises:
        AmbiguityError: the two hints pick different candidates.
        ValueError: ``leftmost_dot_rc`` outside the grid.
    """
    proper = cands.candidates
    uv = cands.points_px
    if len(proper) == 1:
        return 0, "unique"
    by_hint = by_left = None
    if position_hint_m is not None:
        h = np.asarray(position_hint_m, dtype=float).reshape(3)
        d = np.array([np.linalg.norm(s.position_m - h) for s in proper])
        order = np.argsort(d)
        if d[order[0]] < HINT_RATIO * d[order[1]]:
            by_hint = int(order[0])
    if leftmost_dot_rc is not None:
        r0, c0 = (int(v) for v in leftmost_dot_rc)
        if grid is not None and not (0 <= r0 < grid.rows and 0 <= c0 < grid.cols):
            raise ValueError(f"leftmost_dot {leftmost_dot_rc} is outside the {grid.rows}x{grid.cols} grid")
        u_of = []
        for s in proper:
            hit = np.flatnonzero((s.grid_rc[:, 0] == r0) & (s.grid_rc[:, 1] == c0))
            u_of.append(uv[hit[0], 0] if hit.size else np.inf)
        u_of = np.array(u_of)
        order = np.argsort(u_of)
        if np.isfinite(u_of[order[0]]) and u_of[order[1]] - u_of[order[0]] > LEFTMOST_MARGIN_PX:
            by_left = int(order[0])
    if by_hint is not None and by_left is not None and by_hint != by_left:
        a, b = proper[by_hint], proper[by_left]
        raise AmbiguityError(
            f"position_hint_m puts the camera at {_fmt(a.position_m)} ({a.ordering}) but leftmost_dot "
            f"{list(leftmost_dot_rc)} at {_fmt(b.position_m)} ({b.ordering}): fix one of them"  # type: ignore[arg-type]  # by_left is set only from leftmost_dot_rc
        )
    if by_hint is not None:
        return by_hint, "position_hint"
    if by_left is not None:
        return by_left, "leftmost_dot"
    return None, None


def ambiguity_message(cands: GridCandidates, floor_z_m: float = 0.0, *, extra: str = "") -> str:
    """The sentence for a photo whose labelling nothing decides (names every candidate position)."""
    proper = cands.candidates
    listing = " or ".join(f"{_fmt(s.position_m)} ({s.ordering})" for s in proper)
    pos = np.array([s.position_m for s in proper])
    span = float(np.max(np.linalg.norm(pos[:, None] - pos[None], axis=-1)))
    height = float(np.min(pos[:, 2]) - floor_z_m)
    if span < 0.2 * max(height, 1e-9):
        return (
            f"the grid's symmetry leaves {len(proper)} solutions with the camera at nearly the same place, "
            f"turned about the vertical: {listing}{extra}; a position hint cannot tell them apart (the camera "
            "looks almost straight down): give leftmost_dot [r, c] (the dot left-most in the photo)"
        )
    return (
        f"the grid's symmetry leaves {len(proper)} camera positions: {listing}{extra}; give position_hint_m "
        "(a rough camera position, metres off is fine) or leftmost_dot [r, c] (the dot left-most in the photo)"
    )


def resolve_grid_correspondences(
    grid: GridSpec,
    points_px: np.ndarray,
    *,
    image_size_wh: tuple[int, int],
    pixel_size_mm: tuple[float, float],
    focal_length_mm: float | None = None,
    principal_point_px: tuple[float, float] | None = None,
    position_hint_m: ArrayLike | None = None,
    leftmost_dot_rc: tuple[int, int] | None = None,
    floor_z_m: float = 0.0,
) -> Correspondences:
    """World points for the finder's dots, resolving the grid's symmetric ambiguity.

    Args:
        grid: the survey's grid (world XY of dot (r, c) = origin + r row_step + c col_step).
        points_px: (rows*cols, 2) finder output, row-major in the finder's grid order; NaN rows
            (dots not found) are dropped.
        image_size_wh: (W, H) px.
        pixel_size_mm: (dx', dy) mm.
        focal_length_mm: nominal focal length (helps the quick solves).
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
    cands = grid_candidates(
        grid,
        points_px,
        image_size_wh=image_size_wh,
        pixel_size_mm=pixel_size_mm,
        focal_length_mm=focal_length_mm,
        principal_point_px=principal_point_px,
        floor_z_m=floor_z_m,
    )
    k, how = choose_by_hints(cands, position_hint_m=position_hint_m, leftmost_dot_rc=leftmost_dot_rc, grid=grid)
    if k is not None:
        return cands.correspondences(k, how)  # type: ignore[arg-type]  # how is set whenever k is
    raise AmbiguityError(ambiguity_message(cands, floor_z_m))
