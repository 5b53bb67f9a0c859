"""The lower bound on moves (core.plan.leapfrog.bound): below every valid plan, exact on small cases."""

from __future__ import annotations

import numpy as np

from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.bound import moves_lower_bound
from domino_grid.core.plan.site import Inventory, Site, SiteCamera


def _cam(name, pos, look, f_mm=6.0):
    return SiteCamera(name, pos, (look[0], look[1], 0.0), 0.0, (640, 480), (0.0074, 0.0074), f_mm)


def _corridor(cams, length_m=7.0, width_m=2.4) -> Site:
    floor = np.array([[0, 0], [length_m, 0], [length_m, width_m], [0, width_m]], float)
    walls = np.array([[floor[k], floor[(k + 1) % 4]] for k in range(4)], float)
    return Site(floor, walls, tuple(cams), Inventory(8, 2, 1, 1), wall_height_m=3.0, name="test corridor")


def test_one_camera_needs_exactly_one_block():
    site = _corridor([_cam("a", (0.3, 1.2, 3.0), (2.0, 1.2))])
    b = moves_lower_bound(site, time_limit_s=60)
    assert b.cameras == 1
    assert b.exact and b.moves == 4  # a 3 x 3 grid needs 4 tiles, and 4 do
    plan = plan_site(site, PlanOptions(predict=False))
    assert not validate_plan(site, plan) and plan.moves_total >= b.moves


def test_two_views_apart_need_a_chain_and_bound_every_plan():
    # two cameras at the ends of a 9 m corridor looking 1.7 m ahead: their views (about 0.7 - 3.1 m
    # ahead) lie 2 m apart, so no tile serves both and a chain joins them
    site = _corridor([_cam("a", (0.3, 1.2, 2.8), (2.0, 1.2)), _cam("b", (8.7, 1.2, 2.8), (7.0, 1.2))], length_m=9.0)
    b = moves_lower_bound(site, time_limit_s=60)
    assert b.cameras == 2 and b.exact
    assert b.moves > 8  # two disjoint 4-tile grids and at least one tile between them
    for opt in (PlanOptions(predict=False), PlanOptions(strategy="greedy", predict=False)):
        plan = plan_site(site, opt)
        assert not validate_plan(site, plan) and not plan.unplanned
        assert plan.moves_total >= b.moves
