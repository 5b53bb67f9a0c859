"""What each tile move of a plan is for (core.plan.leapfrog.roles): grid tiles, relays and blanks,
checked against the photos' grids independently (which placements contain each grid dot)."""

from __future__ import annotations

import pytest

from domino_grid.core.plan.layout import dot_owners
from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.roles import move_roles, step_roles
from domino_grid.core.sim.planning_sites import l_corridor_even_site


@pytest.fixture(scope="module")
def spread():
    """The L corridor with 6 cameras spread along it: its plan on the floor's lattice bridges the bend
    with a transit step (docs/benchmarks/leapfrog.md's diagnosis)."""
    site = l_corridor_even_site(0)
    plan = plan_site(site, PlanOptions(predict=False, lattice_shifts=()))
    assert validate_plan(site, plan) == [] and plan.unplanned == ()
    return site, plan


def test_every_move_has_one_role_and_the_roles_add_up_to_the_moves(spread):
    _, plan = spread
    roles = move_roles(plan)
    assert len(roles) == plan.moves_total
    assert [(r.step, r.placement) for r in roles] == [(s.step, pid) for s in plan.steps for pid, _ in s.moves]
    per_step = step_roles(plan)
    assert [r.laid for r in per_step] == [len(s.moves) for s in plan.steps]
    assert sum(r.grid + r.relay + r.blank for r in per_step) == plan.moves_total
    assert all(r.photos == tuple(p.name for p in plan.step_photos(r.step)) for r in per_step)


def test_grid_tiles_hold_their_photos_grid_dots_and_relays_hold_none(spread):
    _, plan = spread
    # independently: the placements lying in a photo's step that contain one of its grid dots
    holders: dict[str, set] = {}
    for ph in plan.photos:
        owners = dot_owners(plan.step_placements(ph.step), plan.target, ph.grid.points_world_m()[:, :2])
        assert all(len(o) == 1 for o in owners)  # each grid dot on exactly one placement
        for o in owners:
            holders.setdefault(o[0], set()).add(ph.name)
    for r in move_roles(plan):
        kind = plan.placement(r.placement).kind
        if r.role == "grid":
            assert kind == "dotted" and set(r.photos) == holders[r.placement]
        elif r.role == "relay":
            assert kind == "dotted" and r.placement not in holders and r.photos == ()
        else:
            assert r.role == "blank" and kind != "dotted" and r.placement not in holders


def test_the_bridge_across_the_bend_is_laid_in_a_transit_step_of_relays_and_blanks(spread):
    """The diagnosis of docs/benchmarks/leapfrog.md: the plan's moves beyond its grid tiles are the
    chain across the bend, dotted relays lifted before the next photo and blanks that stay."""
    _, plan = spread
    per_step = step_roles(plan)
    transit = [r for r in per_step if not r.photos]
    assert transit and all(r.relay + r.blank > 0 for r in transit)
    roles = move_roles(plan)
    for r in roles:
        if r.role == "relay":  # lifted before any photo sees it
            assert all(not plan.step_photos(s) for s in plan.placement(r.placement).steps)
    assert sum(r.role == "grid" for r in roles) < plan.moves_total
