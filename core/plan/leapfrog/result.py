"""The plan a leapfrog planning returns: steps, planned photos, placements."""

from __future__ import annotations

from dataclasses import dataclass, field

from ...target import DominoTarget, GridSpec, Placement
from ..layout import Lattice


# ----------------------------------------------------------------------------- plan result
@dataclass(frozen=True)
class PlanStep:
    """One floor state (CONTRACT.md plan.json ``steps``)."""

    step: int
    placements: tuple[str, ...]
    moves: tuple[tuple[str, str | None], ...]
    cameras: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class PlannedCamera:
    """A planned photo: the camera, its step and the grid it will see."""

    name: str
    step: int
    grid: GridSpec
    quality: float
    position_hint_m: tuple[float, float, float]

    @property
    def n_dots(self) -> int:
        return self.grid.n_points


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
    """

    target: DominoTarget
    lattice: Lattice
    placements: tuple[Placement, ...]
    steps: tuple[PlanStep, ...]
    cameras: tuple[PlannedCamera, ...]
    unplanned: tuple[tuple[str, str], ...]
    moves_total: int
    carry_m_total: float
    warnings: tuple[str, ...] = ()
    stats: dict = field(default_factory=dict)

    def placement(self, pid: str) -> Placement:
        for p in self.placements:
            if p.id == pid:
                return p
        raise KeyError(pid)

    def step_placements(self, step: int) -> list[Placement]:
        ids = set(self.steps[step].placements)
        return [p for p in self.placements if p.id in ids]
