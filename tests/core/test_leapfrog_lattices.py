"""The lattice's origin as a planning choice (core.plan.leapfrog.lattices, issue 15): where the site
file fixes no lattice, a plan on a lattice shifted by half a pitch can bridge with fewer tiles; it is
kept only when it moves fewer tiles and is no worse otherwise, and it validates against the site."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.lattices import better_on_shifted, shifted_origins
from domino_grid.core.plan.leapfrog.roles import step_roles
from domino_grid.core.plan.leapfrog.solvability import SolvabilityGuard
from domino_grid.core.plan.site import Site, site_from_dict
from domino_grid.core.sim.planning_sites import l_corridor_even_site


@pytest.fixture(scope="module")
def spread():
    """The L corridor with 6 cameras spread along it, planned on the floor's lattice and with shifts."""
    site = l_corridor_even_site(0)
    return site, plan_site(site, PlanOptions(lattice_shifts=())), plan_site(site, PlanOptions())


def test_shifted_origins_are_fractions_of_a_pitch_without_the_sites_own():
    site = l_corridor_even_site(0)
    got = shifted_origins(site, ((0.0, 0.0), (0.0, 0.5), (0.5, 0.0), (0.5, 0.5), (0.25, 0.75)))
    assert [f for f, _ in got] == [(0.0, 0.5), (0.5, 0.0), (0.5, 0.5), (0.25, 0.75)]
    t = site.target
    o0 = np.array(site.lattice.origin_m)
    for (du, dv), o in got:
        assert np.allclose(np.subtract(o, o0), [du * t.pitch_length_m, dv * t.pitch_width_m])


def test_a_half_pitch_shift_bridges_the_bend_with_a_tile_fewer_and_no_loss_of_accuracy(spread):
    site, floor, plan = spread
    assert floor.unplanned == () and plan.unplanned == ()
    assert validate_plan(site, floor) == [] and validate_plan(site, plan) == []  # against the site itself
    assert plan.moves_total < floor.moves_total
    assert plan.moves_total <= 0.6 * 4 * len(site.cameras)
    assert plan.joint_dot_std_rms_mm <= floor.joint_dot_std_rms_mm
    info = plan.stats["lattice_shift"]
    assert info["shift_pitch"] != [0.0, 0.0] and info["moves_on_floor_lattice"] == floor.moves_total
    assert plan.lattice.origin_m != site.lattice.origin_m
    # the tile saved is a chain tile: as many grid tiles, fewer relays and blanks
    chain = [sum(r.relay + r.blank for r in step_roles(p)) for p in (floor, plan)]
    assert chain[1] < chain[0]


def test_a_lattice_fixed_by_the_site_file_is_not_shifted(spread):
    site, floor, _ = spread
    fixed = replace(site, lattice_origin_m=site.lattice.origin_m)
    plan = plan_site(fixed, PlanOptions(predict=False))
    assert plan.lattice.origin_m == site.lattice.origin_m and "lattice_shift" not in plan.stats
    assert plan.moves_total == floor.moves_total


def test_a_shifted_plan_with_fewer_moves_but_a_higher_predicted_error_is_refused(spread):
    site, floor, plan = spread
    guard = SolvabilityGuard(site)
    assert better_on_shifted(plan, floor, floor, guard)
    worse = replace(plan, joint_dot_std_rms_mm=floor.joint_dot_std_rms_mm + 0.01)
    assert not better_on_shifted(worse, floor, floor, guard)
    assert not better_on_shifted(plan, floor, plan, guard)  # no fewer moves than the best so far
    fewer_cams = replace(plan, unplanned=(("cam00", "test"),))
    assert not better_on_shifted(fewer_cams, floor, floor, guard)


def _u_site() -> Site:
    """A U-shaped floor (9 x 7 m, a 3 x 4 m notch) with six 640 x 480 cameras: on the floor's own
    lattice no whole 3 x 3 grid fits the view of uR (in the U's right arm) without a stray dot or a
    dot under a wall; on the lattice half a pitch over one does (a site of the planner's audit)."""
    cam = {"roll_deg": 0.0, "image_size_px": [640, 480], "pixel_size_mm": [0.0074, 0.0074], "focal_length_mm": 6.0}
    floor = [[0, 0], [9, 0], [9, 7], [6, 7], [6, 3], [3, 3], [3, 7], [0, 7]]
    views = {
        "uL": ([0.3, 6.7, 2.7], [1.5, 5.0, 0]),
        "uLB": ([0.3, 0.3, 2.7], [2.0, 1.8, 0]),
        "uMid": ([4.5, 0.3, 2.7], [4.5, 1.8, 0]),
        "uRB": ([8.7, 0.3, 2.7], [7.2, 1.8, 0]),
        "uR": ([8.7, 6.7, 2.7], [7.5, 5.0, 0]),
        "uNotch": ([4.5, 3.1, 2.6], [4.5, 1.5, 0]),
    }
    return site_from_dict(
        {
            "format": "domino-site/1",
            "floor_m": floor,
            "walls_m": [[floor[k], floor[(k + 1) % len(floor)]] for k in range(len(floor))],
            "wall_height_m": 2.8,
            "cameras": [{"name": n, "position_m": p, "look_at_m": a, **cam} for n, (p, a) in views.items()],
            "inventory": {"dotted": 8, "blank": 2, "half_length": 1, "half_width": 1},
        }
    )


def test_a_shifted_lattice_that_plans_a_camera_more_is_kept():
    """A plan that leaves a camera unplanned is planned on the shifted lattice too, and a plan there
    that plans more cameras is kept even with more moves (before, only fewer moves counted: uR was
    left unplanned, "no 3x3 dot grid fits its view")."""
    site = _u_site()
    floor = plan_site(site, PlanOptions(lattice_shifts=(), predict=False))
    plan = plan_site(site, PlanOptions(predict=False))
    assert "uR" in {u[0] for u in floor.unplanned}
    assert "uR" in {c.camera_name for c in plan.cameras}
    assert len(plan.unplanned) < len(floor.unplanned)
    assert plan.stats["lattice_shift"]["shift_pitch"] != [0.0, 0.0]
    assert validate_plan(site, plan) == []
