"""The planner's solvability guard (core.plan.leapfrog.solvability): a planned photo whose single view
its own Tsai would refuse is weak, by the very function Tsai's refusal uses; the search never trades
a photo for a weaker one; the plan returned names its weak photos."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar, planned_rel_std_f
from domino_grid.core.errors import DegenerateViewError
from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan
from domino_grid.core.plan.leapfrog.solvability import GUARD_SIGMA_PX, SolvabilityGuard
from domino_grid.core.sim.planning_sites import room_site
from domino_grid.core.target import GridSpec


@pytest.fixture(scope="module")
def room():
    return room_site(0)


def _far_grid(cam, distance_m: float) -> GridSpec:
    """A 3 x 3 dot grid (the smallest a plan may use) on the floor ``distance_m`` from the camera's
    foot along its horizontal viewing direction."""
    d = np.asarray(cam.look_at_m[:2]) - np.asarray(cam.position_m[:2])
    d /= np.linalg.norm(d)
    c = np.asarray(cam.position_m[:2]) + distance_m * d
    return GridSpec(3, 3, (c[0] - 0.51, c[1] - 0.382), (0.0, 0.382), (0.51, 0.0))


def test_a_planned_view_tsai_would_refuse_is_weak_and_one_it_solves_is_not(room):
    """The guard's figure is Tsai's own (core.calib.tsai.planned_rel_std_f): a small grid far from
    the camera, photographed with the guard's dot noise, is refused by Tsai and weak for the guard;
    a near one is solved and passes."""
    sc = room.cameras[0]
    cam = sc.to_camera()
    guard = SolvabilityGuard(room)
    assert guard.limit == pytest.approx(0.5 * TsaiOptions.max_rel_std_f)
    near, far = _far_grid(sc, 3.0), _far_grid(sc, 9.0)
    r_near, r_far = guard.rel_std_f(sc.name, near), guard.rel_std_f(sc.name, far)
    assert r_near == planned_rel_std_f(cam, near.points_world_m(), GUARD_SIGMA_PX)
    assert r_near < guard.limit < TsaiOptions.max_rel_std_f < r_far
    kw = dict(image_size_wh=cam.image_size_wh, pixel_size_mm=cam.pixel_size_mm)
    rng = np.random.default_rng(3)
    for grid, solvable in ((near, True), (far, False)):
        P = grid.points_world_m()
        uv = cam.project(P) + rng.normal(0.0, GUARD_SIGMA_PX, (len(P), 2))
        assert np.all(np.isfinite(uv))  # every dot images: the refusal is about perspective
        if solvable:
            calibrate_coplanar(P, uv, **kw, options=TsaiOptions(sigma_px=GUARD_SIGMA_PX))
        else:
            with pytest.raises(DegenerateViewError, match="not separable|too little perspective"):
                calibrate_coplanar(P, uv, **kw, options=TsaiOptions(sigma_px=GUARD_SIGMA_PX))


def test_the_search_never_trades_a_photo_for_a_weaker_one_and_the_plan_names_its_weak_photos(room):
    """The local search and the tie-break start from the beam search's plan and keep only plans whose
    worst photo is not weak or no worse than that plan's: with a guard no plan can meet, the beam
    search plan's worst photo is the bar, every camera is planned, and the
    warnings name each weak photo with its figure and what to change. A plan a photo of which Tsai
    would refuse outright ranks after every plan without one (the key, ``refused``)."""
    guard = SolvabilityGuard(room)
    beam = plan_site(room, PlanOptions(improve=0, tie_break=0))
    searched = plan_site(room, PlanOptions())
    hopeless = plan_site(room, PlanOptions(weak_fraction=0.002))
    for p in (beam, searched, hopeless):
        assert validate_plan(room, p) == [] and p.unplanned == ()
    assert guard.worst(searched) <= max(guard.limit, guard.worst(beam))
    assert searched.moves_total <= beam.moves_total
    # nothing meets 0.01 % of f: the beam search's worst photo is the bar; every photo named
    assert guard.worst(hopeless) <= guard.worst(beam) and hopeless.moves_total <= beam.moves_total
    named = [w for w in hopeless.warnings if "too little perspective for its own Tsai" in w]
    assert len(named) == len(hopeless.cameras)
    assert all("predicted std of f" in w and "longer lens" in w for w in named)
    assert guard.refused(beam) == 0 and guard.refused(hopeless) == 0


def test_weak_fraction_must_be_positive():
    with pytest.raises(ValueError, match="weak_fraction"):
        PlanOptions(weak_fraction=0.0)
    assert dataclasses.replace(PlanOptions(), weak_fraction=float("inf")).weak_fraction == float("inf")
