"""The plan a leapfrog planning returns: steps, planned photos, placements."""

from __future__ import annotations

from dataclasses import dataclass, field

from ...target import DominoTarget, GridSpec, Placement
from ..layout import Lattice


# ----------------------------------------------------------------------------- plan result
@dataclass(frozen=True)
class PlanStep:
    """One floor state (docs/file_format.md plan.json ``steps``)."""

    step: int
    placements: tuple[str, ...]
    moves: tuple[tuple[str, str | None], ...]
    cameras: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class PlannedPhoto:
    """A planned photo: the camera, its step and the grid it will see.

    Attributes:
        name: photo name: the camera's name for its main photo, ``<camera>.sNN`` for an extra photo
            that the fixed camera takes in step NN (two digits).
        step: leapfrog step of the photo.
        grid: the grid it shows (world metres).
        quality: image area spanned by the grid's corner dots / image area.
        position_hint_m: the planned camera centre.
        camera: the camera (site camera name) that takes it; None: ``name``.
    """

    name: str
    step: int
    grid: GridSpec
    quality: float
    position_hint_m: tuple[float, float, float]
    camera: str | None = None

    @property
    def n_dots(self) -> int:
        return self.grid.n_points

    @property
    def camera_name(self) -> str:
        return self.camera or self.name

    @property
    def is_extra(self) -> bool:
        return self.camera is not None and self.camera != self.name


#: Deprecated alias of :class:`PlannedPhoto` (a planned photo, not a camera), kept for old scripts.
PlannedCamera = PlannedPhoto


def extra_photo_name(camera: str, step: int) -> str:
    """Name of the extra photo a fixed camera takes in ``step``: ``<camera>.sNN``."""
    return f"{camera}.s{step:02d}"


@dataclass(frozen=True, eq=False)
class Plan:
    """A leapfrog plan.

    Attributes:
        target: tile dimensions.
        lattice: the dot lattice.
        placements: every physical laying, with the steps it lay through and what it adjoins.
        steps: floor states in order.
        cameras: planned photos (in step order).
        unplanned: (camera name, reason) for cameras that got no grid.
        moves_total: tiles laid over the whole plan (sum of len(step.moves)).
        carry_m_total: summed distance tiles are carried from the placement they were taken from.
        warnings: sentences for the crew or the planner (e.g. near-nadir views).
        stats: timing and the order used.
        extra_photos: further photos the fixed cameras take in other steps where they see a
            complete grid (``<camera>.sNN``; the same pose as the camera's main photo).
        joint_dot_std_rms_mm: predicted RMS length of the world error over every planned dot
            of every photo (joint network covariance from the plan alone), or None when not computed.
    """

    target: DominoTarget
    lattice: Lattice
    placements: tuple[Placement, ...]
    steps: tuple[PlanStep, ...]
    cameras: tuple[PlannedPhoto, ...]
    unplanned: tuple[tuple[str, str], ...]
    moves_total: int
    carry_m_total: float
    warnings: tuple[str, ...] = ()
    stats: dict = field(default_factory=dict)
    extra_photos: tuple[PlannedPhoto, ...] = ()
    joint_dot_std_rms_mm: float | None = None

    @property
    def photos(self) -> tuple[PlannedPhoto, ...]:
        """Every planned photo: the cameras' main photos, then the extra photos, in step order."""
        return tuple(sorted(self.cameras + self.extra_photos, key=lambda c: (c.step, c.is_extra)))

    def step_photos(self, step: int) -> list[PlannedPhoto]:
        """The photos taken in ``step`` (main and extra)."""
        return [c for c in self.photos if c.step == step]

    def placement(self, pid: str) -> Placement:
        for p in self.placements:
            if p.id == pid:
                return p
        raise KeyError(pid)

    def step_placements(self, step: int) -> list[Placement]:
        ids = set(self.steps[step].placements)
        return [p for p in self.placements if p.id in ids]
