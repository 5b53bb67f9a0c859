"""Dot observations of a domino network: which physical tile placement each measured dot lies on.

docs/file_format.md (survey ``placements``): every photo is taken in one leapfrog ``step``; each dot of
its grid belongs to the placement of that step that contains it. The joint solver
(:mod:`core.calib.network_solver`) refines placement poses, so a dot is stored in the *local frame
of its tile* (metres, the tile's own x along its length, y along its width, z = 0 on the
floor) and its world position is recomputed from the placement pose at every iteration:

    p_world = (corner_m + Rz(yaw) q_local, 0)         (target.Placement.local_to_world_m)

Photos with no ``step`` (or with explicit ``points_world_m`` correspondences), or surveys with
no placements, keep fixed nominal world points (``placement_idx == -1``, ``local_xyz_m`` then
holds world coordinates).

A photo whose grid lies on a hand-held board (``board_pose``, docs/file_format.md) has its dots in
the board's own frame (``board_idx >= 0``, ``local_xyz_m`` = (x, y, 0) on the board): the solver
moves them by the board's pose, ``p_world = R_world_board q + t_world_board_m``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..errors import InputError
from ..target import TILE_KINDS, DominoTarget, GridSpec, Placement, yaw_matrix
from .uncertainty import relative_dot_scale

if TYPE_CHECKING:
    pass

#: A grid dot must lie within this fraction of the smaller lattice pitch of one of its tile's
#: dot centres; farther means the grid spec (origin, steps) and the placements disagree.
DOT_MATCH_FRACTION = 0.25
#: The same for a surveyed placement: its pose is where the crew measured it, off its planned pose
#: (which the grid spec is drawn in) by the tile chain's drift, several cm after a long chain; up
#: to just under half a pitch the nearest dot is still unambiguous.
SURVEYED_DOT_MATCH_FRACTION = 0.45


class PhotoPointsLike(Protocol):
    """What :func:`build_observations` reads from a photo (``NetworkPhoto`` has all of it)."""

    # read-only members: frozen dataclasses (NetworkPhoto, SurveyPhoto, PhotoPoints) satisfy them
    @property
    def name(self) -> str: ...
    @property
    def points_px(self) -> np.ndarray | None: ...
    @property
    def grid(self) -> GridSpec | None: ...
    @property
    def points_world_m(self) -> np.ndarray | None: ...
    @property
    def step(self) -> int | None: ...


def photo_board(photo: PhotoPointsLike) -> str | None:
    """The board id a photo's grid lies on (``board_pose``), or None (the photo sees the world)."""
    return getattr(photo, "board_pose", None)


@dataclass(frozen=True, eq=False)
class PhotoPoints:
    """One photo's measured dots (a minimal :class:`PhotoPointsLike`).

    Attributes:
        name: photo (camera) name, used in messages.
        points_px: (N, 2) measured pixels in the grid's (r, c) row-major order, NaN where a
            dot was not measured; None when there are no measurements (planning).
        grid: the camera's dot grid (docs/file_format.md ``grid``), or None with ``points_world_m``.
        points_world_m: (N, 3) fixed world points replacing ``grid`` (arbitrary correspondences).
        step: leapfrog step in which the photo was taken, or None (fixed nominal points).
    """

    name: str
    points_px: np.ndarray | None = None
    grid: GridSpec | None = None
    points_world_m: np.ndarray | None = None
    step: int | None = None


@dataclass(frozen=True, eq=False)
class Observations:
    """Flat arrays, one entry per observed dot (K dots over all photos).

    Attributes:
        photo_idx: (K,) index into ``photo_names``.
        placement_idx: (K,) index into ``placement_ids``; -1 for a fixed world point.
        local_xyz_m: (K, 3) the dot in its tile's local frame (z = 0), metres; for fixed points
            the world position, metres.
        uv_px: (K, 2) measured pixel, NaN when there are no measurements (planning).
        rc: (K, 2) the dot's grid (r, c); (-1, i) for point i of ``points_world_m``.
        photo_names: names of the photos, in input order.
        placement_ids: ids of the placements, in input order.
        photo_steps: the step of each photo (None when it has none).
        board_idx: (K,) index into ``board_ids`` for a dot on a hand-held board (``local_xyz_m``
            then in the board's frame), -1 otherwise; None: no board dots.
        board_ids: ids of the boards, in order of first appearance among the photos.
        dot_scale: (K,) each dot's own localisation std relative to its photo's, >= 1 (the
            finder's ``sigma_px`` of a doubtful or unread dot over the photo's noise, or the
            survey's ``points_sigma_px``: :func:`core.calib.uncertainty.relative_dot_scale`); None: all 1.
    """

    photo_idx: np.ndarray
    placement_idx: np.ndarray
    local_xyz_m: np.ndarray
    uv_px: np.ndarray
    rc: np.ndarray
    photo_names: tuple[str, ...]
    placement_ids: tuple[str, ...]
    photo_steps: tuple[int | None, ...]
    board_idx: np.ndarray | None = None
    board_ids: tuple[str, ...] = ()
    dot_scale: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.board_idx is None:
            object.__setattr__(self, "board_idx", np.full(self.photo_idx.shape, -1, dtype=int))
        if self.dot_scale is None:
            object.__setattr__(self, "dot_scale", np.ones(self.photo_idx.shape))

    @property
    def n(self) -> int:
        """Number of observed dots K."""
        return int(self.photo_idx.size)

    def dot_label(self, k: int) -> str:
        """'(r, c)' of observation k (or '#i' for an arbitrary correspondence)."""
        r, c = (int(v) for v in self.rc[k])
        return f"#{c}" if r < 0 else f"({r}, {c})"

    def subset(self, keep: np.ndarray) -> Observations:
        """The observations selected by a boolean mask or index array."""
        return Observations(
            self.photo_idx[keep],
            self.placement_idx[keep],
            self.local_xyz_m[keep],
            self.uv_px[keep],
            self.rc[keep],
            self.photo_names,
            self.placement_ids,
            self.photo_steps,
            self.board_idx[keep],  # type: ignore[index]  # filled in __post_init__
            self.board_ids,
            self.dot_scale[keep],  # type: ignore[index]  # filled in __post_init__
        )


def validate_placements(placements: Sequence[Placement], target: DominoTarget) -> None:
    """Check ids are unique, kinds known, ``adjoins`` refer to existing ids, sigmas positive.

    Raises:
        InputError: naming the placement and the field to change.
    """
    ids = [p.id for p in placements]
    seen: set[str] = set()
    for i, p in enumerate(placements):
        field = f"placements[{i}]"
        if p.id in seen:
            raise InputError(
                f"placement id {p.id!r} is used twice: give every placement its own id", field=f"{field}.id"
            )
        seen.add(p.id)
        if p.kind not in TILE_KINDS:
            raise InputError(
                f"unknown tile kind {p.kind!r} for placement {p.id!r}; use one of {', '.join(TILE_KINDS)}",
                field=f"{field}.kind",
            )
        for a in p.adjoins:
            if a not in ids:
                raise InputError(
                    f"placement {p.id!r} adjoins {a!r}, which is not a placement id", field=f"{field}.adjoins"
                )
            if a == p.id:
                raise InputError(f"placement {p.id!r} adjoins itself", field=f"{field}.adjoins")
        for name in ("sigma_m", "sigma_yaw_deg"):
            v = getattr(p, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise InputError(
                    f"placement {p.id!r}: {name} must be a positive number, got {v}", field=f"{field}.{name}"
                )
        if not all(np.isfinite(p.corner_m)) or not np.isfinite(p.yaw_deg):
            raise InputError(f"placement {p.id!r}: corner_m / yaw_deg must be finite", field=field)
    del target


def _photo_world_points(photo: PhotoPointsLike, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) nominal world points and (N, 2) rc labels of one photo."""
    if photo.grid is not None:
        return photo.grid.points_world_m(), photo.grid.indices_rc()
    if photo.points_world_m is None:
        raise InputError(f"camera {photo.name!r} has neither a grid nor points_world_m", field=f"cameras[{i}].grid")
    P = np.asarray(photo.points_world_m, dtype=float).reshape(-1, 3)
    if not np.all(np.isfinite(P)):
        raise InputError(
            f"camera {photo.name!r}: points_world_m holds non-finite values", field=f"cameras[{i}].points_world_m"
        )
    rc = np.column_stack([np.full(len(P), -1), np.arange(len(P))])
    return P, rc


def build_observations(
    photos: Sequence[PhotoPointsLike],
    placements: Sequence[Placement] = (),
    target: DominoTarget = DominoTarget(),
    *,
    require_points: bool = True,
) -> Observations:
    """Assign every measured dot of every photo to its placement (docs/file_format.md ``placements``).

    A photo with a ``step`` and a ``grid`` (and a survey with placements) has each of its dots
    matched to the *dotted* placement of that step whose outline contains the dot's nominal
    world position; the dot must also coincide (within ``DOT_MATCH_FRACTION`` of the lattice
    pitch) with one of that tile's dot centres, whose exact local coordinates are stored. Other
    photos keep their nominal world points fixed.

    Args:
        photos: the photos (:class:`PhotoPoints` or ``network_solver.NetworkPhoto``).
        placements: the survey's placements (may be empty).
        target: tile geometry.
        require_points: raise when a photo has no ``points_px``; with False such photos give
            all their dots with NaN pixels (planning / prediction).

    Returns:
        :class:`Observations` (dots with NaN pixels are left out when measurements are given).

    Raises:
        InputError: a dot on no placement of its step, on several, on a blank tile, or off the
            tile's dots (message names the camera, the dot (r, c) and the step); a photo whose
            step has no placements; malformed points.
    """
    placements = tuple(placements)
    validate_placements(placements, target)
    ids = tuple(p.id for p in placements)
    by_step: dict[int, list[int]] = {}
    for pi, p in enumerate(placements):
        for s in p.steps:
            by_step.setdefault(int(s), []).append(pi)
    pitch = min(target.pitch_length_m, target.pitch_width_m)
    local_dots = {k: target.dot_centres_local_m(k) for k in TILE_KINDS}

    cols: dict[str, list] = {k: [] for k in ("photo", "pl", "loc", "uv", "rc", "board", "scale")}
    names = []
    steps: list[int | None] = []
    board_ids = tuple(dict.fromkeys(b for b in (photo_board(ph) for ph in photos) if b is not None))
    for j, ph in enumerate(photos):
        names.append(str(ph.name))
        steps.append(None if ph.step is None else int(ph.step))
        P, rc = _photo_world_points(ph, j)
        n = len(P)
        if ph.points_px is None:
            if require_points:
                raise InputError(f"camera {ph.name!r} has no measured points", field=f"cameras[{j}].points_px")
            uv = np.full((n, 2), np.nan)
            keep = np.ones(n, dtype=bool)
        else:
            uv = np.asarray(ph.points_px, dtype=float)
            if uv.size != 2 * n:
                raise InputError(
                    f"camera {ph.name!r}: {uv.size // 2 if uv.ndim else 0} points_px for a grid "
                    f"of {n} dots: give rows*cols points in the grid's (r, c) order "
                    "(NaN for a missing dot)",
                    field=f"cameras[{j}].points_px",
                )
            uv = uv.reshape(n, 2)
            keep = np.all(np.isfinite(uv), axis=1)
        board = photo_board(ph)
        use_placements = bool(placements) and ph.step is not None and ph.grid is not None and board is None
        pl_idx = np.full(n, -1, dtype=int)
        loc = P.copy()
        if use_placements:
            step = int(ph.step)  # type: ignore[arg-type]  # use_placements: step is set
            cand = by_step.get(step, [])
            if not cand:
                raise InputError(
                    f"camera {ph.name!r} was taken in step {step}, but no placement lists "
                    f"step {step}: fix the camera's step or the placements' steps",
                    field=f"cameras[{j}].step",
                )
            inside = np.zeros((n, len(cand)), dtype=bool)
            for ci, pi in enumerate(cand):
                inside[:, ci] = placements[pi].contains_xy(target, P[:, :2], tol_m=1e-6)
            for d in range(n):
                if not keep[d] and ph.points_px is not None:
                    continue
                hits = [cand[ci] for ci in np.flatnonzero(inside[d])]
                where = f"dot ({rc[d, 0]}, {rc[d, 1]}) of camera {ph.name!r} at world ({P[d, 0]:.3f}, {P[d, 1]:.3f}) m"
                if not hits:
                    raise InputError(
                        f"{where} lies on no placement of step {step}: add the tile to that "
                        "step's placements, or fix the camera's grid or step",
                        field=f"cameras[{j}].grid",
                    )
                if len(hits) > 1:
                    raise InputError(
                        f"{where} lies on several placements of step {step} "
                        f"({', '.join(ids[h] for h in hits)}): tiles of one step may not "
                        "overlap; fix their corner_m/yaw_deg or steps",
                        field="placements",
                    )
                pl = placements[hits[0]]
                if pl.kind != "dotted":
                    raise InputError(
                        f"{where} lies on placement {pl.id!r} of step {step}, a {pl.kind} tile "
                        "with no dots: fix the grid or make that placement dotted",
                        field=f"cameras[{j}].grid",
                    )
                q = (P[d, :2] - np.asarray(pl.corner_m)) @ yaw_matrix(pl.yaw_deg)
                dots = local_dots[pl.kind]
                dist = np.linalg.norm(dots - q, axis=1)
                m = int(np.argmin(dist))
                if dist[m] > (SURVEYED_DOT_MATCH_FRACTION if pl.surveyed else DOT_MATCH_FRACTION) * pitch:
                    if pl.surveyed:
                        raise InputError(
                            f"{where} lies on surveyed placement {pl.id!r} of step {step} but "
                            f"{dist[m]:.3f} m from its nearest dot as measured: check the tile's "
                            "measured corner_m / yaw_deg (a drift of the tile chain this large "
                            "means the tiles were not laid as planned)",
                            field="placements",
                        )
                    raise InputError(
                        f"{where} lies on placement {pl.id!r} of step {step} but "
                        f"{dist[m]:.3f} m from its nearest dot: the grid's origin_m / steps "
                        "do not match the tile lattice",
                        field=f"cameras[{j}].grid",
                    )
                pl_idx[d] = hits[0]
                loc[d] = (dots[m, 0], dots[m, 1], 0.0)
        sel = np.flatnonzero(keep)
        cols["photo"].append(np.full(sel.size, j, dtype=int))
        cols["pl"].append(pl_idx[sel])
        cols["loc"].append(loc[sel])
        cols["uv"].append(uv[sel])
        cols["rc"].append(rc[sel])
        cols["board"].append(np.full(sel.size, -1 if board is None else board_ids.index(board), dtype=int))
        scale = relative_dot_scale(getattr(ph, "points_sigma_px", None))
        if scale is not None and scale.size != n:
            raise InputError(
                f"camera {ph.name!r}: {scale.size} points_sigma_px for a grid of {n} dots: give one std per "
                "dot in the points' order (null for a missing dot)",
                field=f"cameras[{j}].points_sigma_px",
            )
        cols["scale"].append(np.ones(sel.size) if scale is None else scale[sel])

    def cat(key, shape):
        return np.concatenate(cols[key]) if cols[key] else np.zeros(shape)

    return Observations(
        photo_idx=cat("photo", (0,)).astype(int),
        placement_idx=cat("pl", (0,)).astype(int),
        local_xyz_m=cat("loc", (0, 3)).reshape(-1, 3),
        uv_px=cat("uv", (0, 2)).reshape(-1, 2),
        rc=cat("rc", (0, 2)).reshape(-1, 2).astype(int),
        photo_names=tuple(names),
        placement_ids=ids,
        photo_steps=tuple(steps),
        board_idx=cat("board", (0,)).astype(int),
        board_ids=board_ids,
        dot_scale=cat("scale", (0,)).astype(float),
    )
