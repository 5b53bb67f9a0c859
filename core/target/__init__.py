"""Domino target geometry: tiles, dots, grid specs and tile placements (Olsen & Hoover 2001, Sec. 3).

A domino tile is a board of ``tile_length_m`` x ``tile_width_m`` (paper: 1.020 x 0.764 m)
with 2x2 square dots of side ``dot_size_m`` (0.216 m) at its quarter points, so the dots of
adjoining tiles form one lattice of pitch ``tile_length_m / 2`` along the tile's length and
``tile_width_m / 2`` along its width. Tile kinds: ``dotted`` and ``blank`` (full size),
``half_length`` (length halved) and ``half_width`` (width halved); only ``dotted`` carries dots.

A tile's local frame has its origin at the (min-x, min-y) corner when yaw is 0, x along its
length and y along its width; ``yaw_deg`` rotates it counter-clockwise (seen from above) about
+Z through ``corner_m``. All positions are world XY in metres on the floor (z = 0).

Dots are squares on the domino tile (``dot_shape = "square"``, side ``dot_size_m``); printed
targets often have round dots (``dot_shape = "round"``, diameter ``dot_size_m``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    from ..hints import ArrayLike

TILE_KINDS = ("dotted", "blank", "half_length", "half_width")
DOT_SHAPES = ("square", "round")


@dataclass(frozen=True)
class DominoTarget:
    """Tile and dot dimensions (metres), dot polarity (``light`` dots on dark, or ``dark``) and
    dot shape (``square``: side ``dot_size_m``, the domino tile's; ``round``: diameter
    ``dot_size_m``)."""

    tile_length_m: float = 1.020
    tile_width_m: float = 0.764
    dot_size_m: float = 0.216
    dot_polarity: str = "light"
    dot_shape: str = "square"

    def __post_init__(self) -> None:
        if self.dot_shape not in DOT_SHAPES:
            raise InputError(
                f"must be one of {', '.join(DOT_SHAPES)}, got {self.dot_shape!r}", field="target.dot_shape"
            )

    @property
    def dot_area_m2(self) -> float:
        """Area of one dot, m^2 (side^2, or pi d^2 / 4 for round dots)."""
        s = self.dot_size_m
        return s * s if self.dot_shape == "square" else 0.25 * np.pi * s * s

    @property
    def dot_half_extents_lattice(self) -> tuple[float, float]:
        """The dot's half-size in lattice units along the pitch_length and pitch_width axes
        (half side or radius over each pitch: 0.212 x 0.283 for the paper's tiles)."""
        h = self.dot_size_m / 2.0
        return (h / self.pitch_length_m, h / self.pitch_width_m)

    @property
    def pitch_length_m(self) -> float:
        """Dot lattice pitch along the tile's length (0.510 m by default)."""
        return self.tile_length_m / 2.0

    @property
    def pitch_width_m(self) -> float:
        """Dot lattice pitch along the tile's width (0.382 m by default)."""
        return self.tile_width_m / 2.0

    def tile_size_m(self, kind: str) -> tuple[float, float]:
        """(length, width) of a tile of ``kind`` in metres."""
        if kind in ("dotted", "blank"):
            return (self.tile_length_m, self.tile_width_m)
        if kind == "half_length":
            return (self.tile_length_m / 2.0, self.tile_width_m)
        if kind == "half_width":
            return (self.tile_length_m, self.tile_width_m / 2.0)
        raise ValueError(f"unknown tile kind {kind!r}; use one of {', '.join(TILE_KINDS)}")

    def dot_centres_local_m(self, kind: str) -> np.ndarray:
        """Dot centres (k, 2) in the tile's local frame: 4 for ``dotted``, none otherwise.

        Order: (L/4, W/4), (3L/4, W/4), (L/4, 3W/4), (3L/4, 3W/4).
        """
        if kind != "dotted":
            self.tile_size_m(kind)  # validates the kind
            return np.zeros((0, 2))
        L, W = self.tile_length_m, self.tile_width_m
        return np.array([[L / 4, W / 4], [3 * L / 4, W / 4], [L / 4, 3 * W / 4], [3 * L / 4, 3 * W / 4]])

    def dot_corners_local_m(self, kind: str) -> np.ndarray:
        """Square dot outlines (k, 4, 2) in the tile's local frame, counter-clockwise."""
        c = self.dot_centres_local_m(kind)
        h = self.dot_size_m / 2.0
        off = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
        return c[:, None, :] + off[None, :, :]


def yaw_matrix(yaw_deg: float) -> np.ndarray:
    """2x2 counter-clockwise rotation (seen from above) by ``yaw_deg``."""
    a = np.radians(yaw_deg)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


@dataclass(frozen=True)
class GridSpec:
    """A rectilinear dot grid as a camera sees it (docs/file_format.md ``grid``).

    World XY of dot (r, c) = origin_m + r * row_step_m + c * col_step_m, z = 0.
    """

    rows: int
    cols: int
    origin_m: tuple[float, float]
    row_step_m: tuple[float, float]
    col_step_m: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "rows", int(self.rows))
        object.__setattr__(self, "cols", int(self.cols))
        for name in ("origin_m", "row_step_m", "col_step_m"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))

    @property
    def n_points(self) -> int:
        return self.rows * self.cols

    def indices_rc(self) -> np.ndarray:
        """(rows*cols, 2) integer (r, c), row-major."""
        r, c = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
        return np.column_stack([r.ravel(), c.ravel()])

    def points_world_m(self) -> np.ndarray:
        """(rows*cols, 3) world points, row-major over (r, c), z = 0."""
        rc = self.indices_rc().astype(float)
        xy = (
            np.asarray(self.origin_m)
            + rc[:, :1] * np.asarray(self.row_step_m)
            + rc[:, 1:] * np.asarray(self.col_step_m)
        )
        return np.column_stack([xy, np.zeros(len(xy))])

    def to_dict(self) -> dict:
        return {
            "rows": self.rows,
            "cols": self.cols,
            "origin_m": list(self.origin_m),
            "row_step_m": list(self.row_step_m),
            "col_step_m": list(self.col_step_m),
        }


@dataclass(frozen=True)
class Placement:
    """One physical tile placement (docs/file_format.md ``placements``)."""

    id: str
    kind: str
    corner_m: tuple[float, float]
    yaw_deg: float = 0.0
    steps: tuple[int, ...] = ()
    adjoins: tuple[str, ...] = ()
    surveyed: bool = False
    sigma_m: float | None = None
    sigma_yaw_deg: float | None = None
    #: a surveyed tile held out of the solve: its measured pose only checks the result (surveyors' check point)
    check_only: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "corner_m", tuple(float(x) for x in self.corner_m))
        object.__setattr__(self, "yaw_deg", float(self.yaw_deg))
        object.__setattr__(self, "steps", tuple(int(s) for s in self.steps))
        object.__setattr__(self, "adjoins", tuple(str(a) for a in self.adjoins))

    def local_to_world_m(
        self, xy_local_m: np.ndarray, *, corner_m: ArrayLike | None = None, yaw_deg: float | None = None
    ) -> np.ndarray:
        """Tile-local XY (N, 2) -> world XY (N, 2); optionally with a perturbed pose."""
        c = np.asarray(self.corner_m if corner_m is None else corner_m, dtype=float)
        R = yaw_matrix(self.yaw_deg if yaw_deg is None else yaw_deg)
        return np.asarray(xy_local_m, dtype=float).reshape(-1, 2) @ R.T + c

    def dot_centres_world_m(self, target: DominoTarget) -> np.ndarray:
        """World XY (k, 2) of this placement's dot centres (none for non-dotted kinds)."""
        return self.local_to_world_m(target.dot_centres_local_m(self.kind))

    def outline_world_m(self, target: DominoTarget) -> np.ndarray:
        """World XY (4, 2) of the tile outline, counter-clockwise."""
        L, W = target.tile_size_m(self.kind)
        return self.local_to_world_m(np.array([[0, 0], [L, 0], [L, W], [0, W]], dtype=float))

    def contains_xy(self, target: DominoTarget, xy_m: np.ndarray, tol_m: float = 1e-6) -> np.ndarray:
        """Boolean (N,): which world XY points lie on this tile."""
        R = yaw_matrix(self.yaw_deg)
        local = (np.asarray(xy_m, dtype=float).reshape(-1, 2) - np.asarray(self.corner_m)) @ R
        L, W = target.tile_size_m(self.kind)
        return (
            (local[:, 0] >= -tol_m) & (local[:, 0] <= L + tol_m) & (local[:, 1] >= -tol_m) & (local[:, 1] <= W + tol_m)
        )
