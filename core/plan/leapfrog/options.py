"""Options of the leapfrog planner (:class:`PlanOptions`) and its cost constants."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ...geometry.camera_model import TsaiCamera

_BIG = 1e9
_EPS_COST = 1e-6


@dataclass(frozen=True)
class PlanOptions:
    """Options of :func:`plan_site`.

    Attributes:
        margin_px: grid dots must image at least this far inside the image border.
        stray_margin_px: a dot any part of which images within this distance of the image counts
            as seen (it would be a stray dot if it is not in the grid).
        aim_tolerance_deg: how far (deg, about any axis) a camera may really point off its
            planned aim: both margins grow by the farthest any pixel of that camera's image then
            moves (:meth:`margins_px`), so every grid stays complete and no stray dot comes into
            view. 0: cameras aimed to the plan by their live view (docs/file_format.md, plan options).
        min_dot_px: grid dots must image at least this big (square root of the imaged area).
        samples_per_dot: s x s sample points per dot square for the visibility tests.
        min_rows, min_cols: smallest grid (the brief: at least 3 x 3).
        min_quality_ratio: accept grids whose image spread is at least this fraction of the
            camera's best grid; among them the planner picks the one costing fewest moves.
        max_candidates: grid candidates kept per camera.
        n_exact: candidates whose transition is simulated exactly per camera.
        lookahead: also try grids that the next 1..lookahead cameras of the order see exactly as
            well (photographed in the same step at no extra move).
        future_weight: weight of the estimated bridge from a grid to the next camera's grids when
            choosing among a camera's grids (0: greedy).
        order: "auto" (plan the site order and travelling-salesman orders, keep the best), "tsp"
            or "site".
        n_orders: travelling-salesman paths (different starts) to plan; 0: 3 for up to 40
            cameras (each also reversed with "auto"), else 1.
        reuse: reuse tiles already lying where they are needed (False: every camera's tiles are
            laid afresh, keeping only one anchor: the naive baseline).
        merge: photograph several cameras in one step when one floor state suits them all.
        keep_extras: leave tiles that are in nobody's way on the floor while inventory allows
            (saves no moves in practice and makes the crew walk back for them: off by default).
        half_cost: Dijkstra cost of laying a half tile (full tiles cost 1).
        band_cost: extra cost of a full tile laid where the photographed camera sees it.
        strategy: "auto" (plan with shared blocks and camera by camera, keep the better),
            "blocks" (a set cover of the cameras by shared tile blocks along a cheap tour,
            :mod:`core.plan.leapfrog.cover`), "cameras" (one camera after the other along the
            orders of ``order``: the planner before shared blocks) or "greedy" (the simple
            baseline of issue 15: 2 x 2-tile blocks by greedy set cover on a shortest tour).
        share_quality_ratio: a grid that another camera of the step sees on the same tiles may
            span down to this fraction of the camera's best grid (shared tiles tie the cameras
            directly, which the network's accuracy gains more from than from a wider grid).
        beam_width: partial block sequences kept per depth by the block search on sites of up to
            40 cameras; the search also runs with ``beam_width_small`` and the sequences of both
            are planned (the wide beam finds 4-6 moves fewer on the T junctions, the narrow one a
            move fewer on a hall: neither finds every best plan).
        beam_width_small: the narrow beam of small sites.
        beam_width_large: the beam on sites of more than 40 cameras (keeps 200 cameras' planning time).
        extra_photos: in every further step where a (fixed) camera sees a complete grid, plan an
            extra photo ``<camera>.sNN`` when they lower the predicted world error.
        all_extra_photos: plan an extra photo in EVERY further step where a camera sees a complete
            grid, whether or not it lowers the predicted world error (every camera fixed; the
            experiment of issue 11). The candidates are listed in ``stats["extra_candidate_names"]``
            either way.
        revisit: cameras (fixed) to photograph once more at the end: after every other camera the
            chain is laid on into their view again and they take an extra photo ``<camera>.sNN``
            of it, which ties the chain's end to its start when they saw it early (a loop
            closure: bench/fixed_links.py); the plan keeps every extra photo then.
        close_loop: revisit (as ``revisit``) the camera of the first step whose grid lies nearest the
            chain's end: the chain then ends where it began, seen by one fixed camera at both ends.
        predict: compute the plan's predicted world error (joint network covariance; needed to
            decide on extra photos).
        tie_break: on sites of up to 16 cameras, among the runs' different plans planning as
            many cameras with as few weak photos (:mod:`core.plan.leapfrog.solvability`: a grid
            the camera's own Tsai would refuse) in as few moves as the best, predict the world
            error of up to this many (the best first, then least carrying) and keep the most
            accurate (needs ``predict``; 0 or 1: the least carrying).
        improve: on sites of up to 16 cameras, improve this many of the best block sequences by
            exact local search (drop a block, swap two, replace one:
            :mod:`core.plan.leapfrog.improve`; 0: off). With ``predict`` it keeps a change only
            when the plan's predicted world error stays no worse than the beam search's plan
            (fewer moves never cost accuracy; docs/benchmarks/leapfrog.md).
        improve_alternatives: replacement blocks tried per position of a sequence.
        weak_fraction: a planned photo is weak when the predicted relative std of f of its single
            view exceeds this fraction of Tsai's refusal threshold (``TsaiOptions.max_rel_std_f``;
            :mod:`core.plan.leapfrog.solvability`): the local search and the tie-break never keep
            a plan whose worst photo is weak and worse than the beam search plan's, and the plan's
            warnings name its weak photos. ``inf``: no such test (photos Tsai would refuse outright
            still rank every plan with them last).
        lattice_shifts: where the site file fixes no lattice, on sites of up to 16 cameras, also
            plan on the lattice origins shifted by these (du, dv) fractions of a pitch (screened
            by the block search alone first) and keep a plan moving fewer tiles that is no worse
            otherwise, its predicted world error included (:mod:`core.plan.leapfrog.lattices`: a
            bridge spans whole lattice cells, so the origin decides its tiles). Default: half a
            pitch along both axes (on the benchmark the one shift that pays: the other two
            half-pitch shifts found nothing more and cost a refused full plan on the sample site).
            (): the floor's lattice only.
        lattice_shift_above: shifted lattices are tried only for plans moving more than this
            fraction of 4 tiles per camera (issue 15's yardstick of fresh tiles; 0: always): the
            screens cost about half a plan each, spent where the chain, not the grids, dominates.
        roi_min_cells: floors whose bounding box holds more lattice cells than this (about
            90 x 90 m) are planned on their region of interest only: the cameras' footprints and
            corridors joining them (:mod:`core.plan.leapfrog.roi`).
    """

    margin_px: float = 8.0
    stray_margin_px: float = 2.0
    aim_tolerance_deg: float = 0.0
    min_dot_px: float = 5.0
    samples_per_dot: int = 5
    min_rows: int = 3
    min_cols: int = 3
    min_quality_ratio: float = 0.5
    max_candidates: int = 60
    n_exact: int = 4
    lookahead: int = 3
    future_weight: float = 1.0
    n_orders: int = 0
    order: str = "auto"
    reuse: bool = True
    merge: bool = True
    keep_extras: bool = False
    half_cost: float = 1.6
    band_cost: float = 0.25
    strategy: str = "auto"
    share_quality_ratio: float = 0.05
    beam_width: int = 96
    beam_width_small: int = 32
    beam_width_large: int = 8
    extra_photos: bool = True
    all_extra_photos: bool = False
    revisit: tuple[str, ...] = ()
    close_loop: bool = False
    predict: bool = True
    tie_break: int = 6
    improve: int = 3
    improve_alternatives: int = 3
    weak_fraction: float = 0.5
    roi_min_cells: int = 40_000
    lattice_shifts: tuple[tuple[float, float], ...] = ((0.5, 0.5),)
    lattice_shift_above: float = 0.6

    def __post_init__(self) -> None:
        if self.order not in ("auto", "tsp", "site"):
            raise ValueError("order must be 'auto', 'tsp' or 'site'")
        if self.min_rows < 2 or self.min_cols < 2:
            raise ValueError("grids need at least 2 rows and 2 columns")
        if not 0.0 < self.min_quality_ratio <= 1.0:
            raise ValueError("min_quality_ratio must be in (0, 1]")
        if self.strategy not in ("auto", "blocks", "cameras", "greedy"):
            raise ValueError("strategy must be 'auto', 'blocks', 'cameras' or 'greedy'")
        if not self.weak_fraction > 0.0:
            raise ValueError("weak_fraction must be positive (inf: no guard)")
        if not 0.0 < self.share_quality_ratio <= 1.0:
            raise ValueError("share_quality_ratio must be in (0, 1]")
        if self.lattice_shift_above < 0.0 or any(not (0.0 <= x < 1.0) for sh in self.lattice_shifts for x in sh):
            raise ValueError("lattice_shifts are (du, dv) pitch fractions in [0, 1); lattice_shift_above >= 0")
        if not 0.0 <= self.aim_tolerance_deg <= 10.0:
            raise ValueError("aim_tolerance_deg must be between 0 and 10")

    def margins_px(self, camera: TsaiCamera) -> tuple[float, float]:
        """(grid dot margin, stray dot margin) in px for ``camera``: ``margin_px`` and
        ``stray_margin_px``, each grown by :func:`aim_shift_px` of ``aim_tolerance_deg``."""
        shift = aim_shift_px(camera, self.aim_tolerance_deg)
        return self.margin_px + shift, self.stray_margin_px + shift


def aim_shift_px(camera: TsaiCamera, tolerance_deg: float) -> float:
    """The farthest any pixel of ``camera``'s image moves (px) when the camera turns by up to
    ``tolerance_deg`` about any axis through its centre. A ray at angle theta off the axis moves
    fastest radially (f / cos^2 theta per radian; tangentially, which covers roll, f / cos theta),
    and the image corner has the largest theta: the bound is f (tan(theta_c + a) - tan theta_c), a
    the tolerance, theta_c = atan(r / f), r the corner's distance from the principal point, f in px
    (a pinhole; barrel distortion only moves the edges less)."""
    if tolerance_deg <= 0.0:
        return 0.0
    (w, h), (cx, cy) = camera.image_size_wh, camera.principal_point_px
    r = max(math.hypot(u - cx, v - cy) for u in (-0.5, w - 0.5) for v in (-0.5, h - 0.5))
    f = camera.fy_px
    theta_c = math.atan2(r, f)
    return f * (math.tan(min(theta_c + math.radians(tolerance_deg), math.radians(89.0))) - r / f)
