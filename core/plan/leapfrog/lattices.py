"""The lattice's origin as a planning choice (:func:`on_shifted_lattices`).

Where the site file fixes no lattice (docs/file_format.md ``site.lattice``), every tile snaps to a
lattice whose tile corners line up with the floor's bounding-box corner
(:meth:`core.plan.layout.Lattice.for_floor`). That origin is arbitrary, and it decides a plan's
chain: a bridge between two grids spans a whole number of lattice cells (half a tile), so a gap of
an odd number of cells costs half a tile more than it spans, and which dots a camera sees fully, or
sees at all, at the edge of its view moves with the origin. Issue 15's L corridor with six cameras
spread along it (docs/benchmarks/leapfrog.md) needs 15 moves on the floor's lattice (its bend is
crossed by a 9-cell bridge: five tiles) and 14 on the lattice half a pitch over (four tiles).
(docs/benchmarks/leapfrog.md has the 16 quarter-pitch shifts of two sites.)

:func:`on_shifted_lattices` plans the site again on the lattice origins shifted by fractions of a
pitch (``PlanOptions.lattice_shifts``; by default half a pitch along both axes), first with the block search alone (a
screen: one beam, no local search, no tie-break, no prediction), and in full only where that
screen plans more cameras or as many moving fewer tiles than the plan so far. A shifted plan is
kept only when it plans more cameras (a camera whose view holds no whole grid on the floor's
lattice may on another), or as many moving fewer tiles, and is no worse otherwise: no photo
refused by its own Tsai, its worst photo no weaker (:mod:`.solvability`), the tile laid last
staying into the next step as often, and, where it plans as many cameras, its predicted world
error (``Plan.joint_dot_std_rms_mm``, when predicted) no higher than the floor lattice's plan:
fewer tiles are never bought with accuracy.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from .options import PlanOptions
from .ranking import _last_laid_lapses
from .solvability import SolvabilityGuard, guard_limit

if TYPE_CHECKING:
    from collections.abc import Callable

    from ..site import Site
    from .result import Plan


def shifted_origins(
    site: Site, shifts: tuple[tuple[float, float], ...]
) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The lattice origins :func:`on_shifted_lattices` tries: ((du, dv) in pitches, world origin_m)
    for each shift of ``shifts`` (fractions of a pitch along the lattice's u and v), the site's own
    origin (0, 0) left out."""
    lat = site.lattice
    out = []
    for du, dv in shifts:
        if du == dv == 0:
            continue
        o = lat.to_world(np.array([[du, dv]]))[0]
        out.append(((float(du), float(dv)), (float(o[0]), float(o[1]))))
    return out


def _screen_options(options: PlanOptions) -> PlanOptions:
    """The screen: the block search with one (the narrow) beam, no local search, no tie-break, no
    prediction (about a fifth of a full plan's CPU on the sample site)."""
    return replace(
        options,
        strategy="blocks",
        beam_width=options.beam_width_small,
        improve=0,
        tie_break=0,
        predict=False,
        extra_photos=False,
        lattice_shifts=(),
    )


def _rank(plan: Plan) -> tuple[int, int]:
    """Plans compared on a shifted lattice: the fewest cameras left unplanned, then the fewest moves."""
    return len(plan.unplanned), plan.moves_total


def better_on_shifted(candidate: Plan, reference: Plan, best: Plan, guard: SolvabilityGuard) -> bool:
    """Whether ``candidate`` (a plan on a shifted lattice) replaces ``best``: it plans more cameras
    than ``best``, or as many moving fewer tiles, and is no worse than ``reference`` (the floor
    lattice's plan) in anything else (module docstring; the predicted world error is compared
    between plans of as many cameras only)."""
    if _rank(candidate) >= _rank(best):
        return False
    if guard.refused(candidate) > guard.refused(reference):
        return False
    if guard.worst(candidate) > max(guard.limit, guard.worst(reference)):
        return False
    if _last_laid_lapses(candidate) > _last_laid_lapses(reference):
        return False
    e_new, e_ref = candidate.joint_dot_std_rms_mm, reference.joint_dot_std_rms_mm
    if len(candidate.unplanned) == len(reference.unplanned) and e_ref is not None and (e_new is None or e_new > e_ref):
        return False
    return True


def on_shifted_lattices(
    site: Site, plan: Plan, options: PlanOptions, plan_fn: Callable[[Site, PlanOptions], Plan]
) -> Plan:
    """The best of ``plan`` (planned on the site's lattice) and the site's plans on shifted lattices.

    Args:
        site: the site; its file fixes no lattice (``site.lattice_origin_m`` is None).
        plan: the site's plan on its own lattice with ``options``.
        options: the planning options (``lattice_shifts``: the (du, dv) shifts tried, pitches).
        plan_fn: ``plan_fn(site, options) -> Plan``: plans a site on its lattice (no further shifts).

    Returns:
        ``plan``, or the plan on a shifted lattice that :func:`better_on_shifted` prefers (its
        ``lattice`` is the shifted one); either way ``stats["lattice_shift"]`` says what was tried:
        ``tried`` (shifts screened), ``planned`` (of them planned in full), ``shift_pitch`` ((du, dv)
        of the plan kept, pitches), ``moves_on_floor_lattice`` and ``cpu_s``.
    """
    c0 = time.process_time()
    guard = SolvabilityGuard(site, limit=guard_limit(options.weak_fraction))
    best, shift, planned = plan, (0.0, 0.0), 0
    origins = shifted_origins(site, options.lattice_shifts)
    for frac, origin in origins:
        shifted = replace(site, lattice_origin_m=origin)
        screen = plan_fn(shifted, _screen_options(options))
        if _rank(screen) >= _rank(best):
            continue
        planned += 1
        full = plan_fn(shifted, replace(options, lattice_shifts=()))
        if better_on_shifted(full, plan, best, guard):
            best, shift = full, frac
    info = {
        "tried": len(origins),
        "planned": planned,
        "shift_pitch": [round(shift[0], 4), round(shift[1], 4)],
        "moves_on_floor_lattice": plan.moves_total,
        "cpu_s": round(time.process_time() - c0, 3),
    }
    return replace(best, stats=dict(best.stats, lattice_shift=info))
