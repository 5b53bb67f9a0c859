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
