"""What each tile move of a plan is for (:func:`move_roles`): the breakdown behind a plan's moves.

Every move (a tile laid in a step, docs/file_format.md plan.json ``steps[].moves``) is one of:

- **grid**: a dotted tile whose dots lie on the grid of a photo taken in a step it lies through;
- **relay**: a dotted tile that puts no dot on any photo's grid: it is there to tie the chain
  (Olsen & Hoover's leapfrogged tiles between two grids, or the inventory's dotted tiles laid as a
  bridge in a transit step and lifted before the next photo);
- **blank**: a blank or half tile (no dots): a bridge through a view where dots would be stray.

A plan moving fewer tiles must save one of these; :func:`step_roles` counts them per step (the
diagnosis of issue 15's misses in docs/benchmarks/leapfrog.md and ``bench/leapfrog.py --roles``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .result import Plan

#: Largest distance between a tile's dot and a grid dot taken to be the same dot, metres.
_SAME_DOT_M = 1e-3


@dataclass(frozen=True)
class MoveRole:
    """One tile move and what it is for.

    Attributes:
        step: step in which the tile is laid.
        placement: placement id laid.
        kind: tile kind (``dotted``, ``blank``, ``half_length``, ``half_width``).
        role: ``grid``, ``relay`` or ``blank`` (module docstring).
        photos: the photos whose grids its dots lie on (empty unless ``grid``).
        from_placement: the placement the tile was taken from (None: from the stack).
    """

    step: int
    placement: str
    kind: str
    role: str
    photos: tuple[str, ...]
    from_placement: str | None


@dataclass(frozen=True)
class StepRoles:
    """The moves of one step counted by role."""

    step: int
    photos: tuple[str, ...]
    grid: int
    relay: int
    blank: int

    @property
    def laid(self) -> int:
        return self.grid + self.relay + self.blank


def move_roles(plan: Plan) -> list[MoveRole]:
    """Every move of ``plan`` with its role, in step order (the order of ``steps[].moves``).

    Args:
        plan: a plan (:func:`core.plan.leapfrog.plan_site`, or one read from plan.json).

    Returns:
        One :class:`MoveRole` per move; ``len`` equals ``plan.moves_total``.
    """
    grids = [(ph.name, ph.step, np.asarray(ph.grid.points_world_m(), float)[:, :2]) for ph in plan.photos]
    out = []
    for st in plan.steps:
        for pid, frm in st.moves:
            p = plan.placement(pid)
            dots = p.dot_centres_world_m(plan.target)
            on = []
            if len(dots):
                for name, step, pts in grids:
                    if step in p.steps and len(pts):
                        d = np.linalg.norm(dots[:, None, :] - pts[None, :, :], axis=2)
                        if bool((d.min(axis=1) < _SAME_DOT_M).any()):
                            on.append(name)
            role = "grid" if on else ("relay" if p.kind == "dotted" else "blank")
            out.append(MoveRole(st.step, pid, p.kind, role, tuple(on), frm))
    return out


def step_roles(plan: Plan) -> list[StepRoles]:
    """Per step of ``plan``: the photos taken and its moves counted by role (:func:`move_roles`)."""
    roles = move_roles(plan)
    out = []
    for st in plan.steps:
        mine = [r.role for r in roles if r.step == st.step]
        photos = tuple(ph.name for ph in plan.step_photos(st.step))
        out.append(StepRoles(st.step, photos, mine.count("grid"), mine.count("relay"), mine.count("blank")))
    return out
