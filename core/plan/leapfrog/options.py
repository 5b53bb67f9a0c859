"""Options of the leapfrog planner (:class:`PlanOptions`) and its cost constants."""

from __future__ import annotations

from dataclasses import dataclass

_BIG = 1e9
_EPS_COST = 1e-6


@dataclass(frozen=True)
class PlanOptions:
    """Options of :func:`plan_site`.

    Attributes:
        margin_px: grid dots must image at least this far inside the image border.
        stray_margin_px: a dot any part of which images within this distance of the image counts
            as seen (it would be a stray dot if it is not in the grid).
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
    """

    margin_px: float = 8.0
    stray_margin_px: float = 2.0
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

    def __post_init__(self) -> None:
        if self.order not in ("auto", "tsp", "site"):
            raise ValueError("order must be 'auto', 'tsp' or 'site'")
        if self.min_rows < 2 or self.min_cols < 2:
            raise ValueError("grids need at least 2 rows and 2 columns")
        if not 0.0 < self.min_quality_ratio <= 1.0:
            raise ValueError("min_quality_ratio must be in (0, 1]")
