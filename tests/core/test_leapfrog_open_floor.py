"""Leapfrogging a chain over open floor to a camera whose grid takes every dotted tile.

A 1080p camera 9 m up sees a big grid: its best grids take all 12 dotted tiles of the inventory,
so the last stretch of the chain into its grid can only be laid with the blanks and halves. When
the gap from the other camera's grid is longer than one step's inventory, the chain must be walked
over as many transit steps as it takes, each leap stopping where the photo step can lay the rest.
"""

import numpy as np
import pytest

from domino_grid.core.plan.leapfrog import plan_site, validate_plan
from domino_grid.core.plan.site import Inventory, Site, SiteCamera

FLOOR_LENGTH_M, FLOOR_WIDTH_M = 70.0, 30.0
INVENTORY = Inventory(dotted=12, blank=4, half_length=2, half_width=2)


def _hd_camera(name: str, position_m, look_at_m, focal_length_mm: float) -> SiteCamera:
    return SiteCamera(name, position_m, look_at_m, 0.0, (1920, 1080), (0.003, 0.003), focal_length_mm)


def _open_floor_site(w1_x_m: float) -> Site:
    """No interior walls: w0 near a corner, w1 ``w1_x_m`` along the floor's long side."""
    floor = np.array([[0, 0], [FLOOR_LENGTH_M, 0], [FLOOR_LENGTH_M, FLOOR_WIDTH_M], [0, FLOOR_WIDTH_M]], dtype=float)
    walls = np.array([[floor[k], floor[(k + 1) % 4]] for k in range(4)], dtype=float)
    cams = (
        _hd_camera("w0", (1.0, 1.0, 9.0), (8.0, 8.0, 0.0), 8.0),
        _hd_camera("w1", (w1_x_m, 1.0, 9.0), (w1_x_m, 10.0, 0.0), 12.0),
    )
    return Site(floor, walls, cams, INVENTORY, wall_height_m=10.0, name=f"open_floor_w1at{w1_x_m:g}")


@pytest.mark.parametrize("w1_x_m", [30.0, 40.0])
def test_a_chain_longer_than_the_inventory_is_walked_over_open_floor(w1_x_m):
    site = _open_floor_site(w1_x_m)
    plan = plan_site(site)
    assert plan.unplanned == ()
    assert sorted(c.name for c in plan.cameras) == ["w0", "w1"]
    assert validate_plan(site, plan) == []
    # the gap (about 28-38 tile lengths) is more than one step's 20 tiles: at least one transit step
    assert any(not s.cameras for s in plan.steps)
    assert all(len(s.placements) <= INVENTORY.total for s in plan.steps)


def _passage_site(half_length: int) -> Site:
    """Two rooms joined by a 0.6 m x 2 m passage: only half-length tiles fit in it, four in a row."""
    floor = np.array([[0, 0], [6, 0], [6, 8], [0, 8]], dtype=float)
    walls = np.array(
        [
            [[0, 3], [2.0, 3]],
            [[2.6, 3], [6, 3]],
            [[0, 5], [2.0, 5]],
            [[2.6, 5], [6, 5]],
            [[2.0, 3], [2.0, 5]],
            [[2.6, 3], [2.6, 5]],
        ],
        dtype=float,
    )
    cams = (
        SiteCamera("a", (0.3, 0.3, 2.7), (2.3, 1.8, 0.0), 0.0, (640, 480), (0.0074, 0.0074), 6.0),
        SiteCamera("b", (5.7, 7.7, 2.7), (3.7, 6.2, 0.0), 0.0, (640, 480), (0.0074, 0.0074), 6.0),
    )
    return Site(floor, walls, cams, Inventory(8, 0, half_length, 0), wall_height_m=3.0)


def test_the_reason_names_a_passage_only_where_the_route_crosses_one():
    # one half tile cannot walk a passage four half tiles long: the reason says so, with the counts
    plan = plan_site(_passage_site(1))
    assert [n for n, _ in plan.unplanned] == ["b"]
    reason = plan.unplanned[0][1]
    assert "no chain of tiles" in reason and "passage of 4 half_length tiles" in reason and "has 1" in reason
    # two are enough: a leap keeps the last half tile and lays the other ahead of it
    site = _passage_site(2)
    plan = plan_site(site)
    assert plan.unplanned == () and validate_plan(site, plan) == []
