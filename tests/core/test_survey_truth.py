"""The truth of a planned survey (core.sim.synthetic.survey_truth): tiles laid with the solver's laying
error along the chain, surveyed tiles measured with their own error."""

import numpy as np
import pytest

from domino_grid.core.sim.synthetic import survey_as_measured, true_placements
from domino_grid.core.target import Placement, yaw_matrix

L = 1.02


def _chain(n, surveyed=()):
    return [
        Placement(
            f"t{i}",
            "dotted",
            (i * L, 0.0),
            0.0,
            (0,),
            (f"t{i - 1}",) if i else (),
            f"t{i}" in surveyed,
            0.002 if f"t{i}" in surveyed else 0.0012,
            0.1 if f"t{i}" in surveyed else 0.05,
        )
        for i in range(n)
    ]


def test_laying_errors_follow_the_adjoinment_prior_and_the_first_tile_is_at_nominal():
    plan = _chain(6, surveyed=("t3",))
    rel_xy, rel_yaw = [], []
    for seed in range(400):
        t = {p.id: p for p in true_placements(plan, seed)}
        assert np.allclose(t["t0"].corner_m, (0, 0), atol=1e-9) and abs(t["t0"].yaw_deg) < 1e-7
        for i in range(1, 6):
            a, b = t[f"t{i - 1}"], t[f"t{i}"]
            # the edge error in the adjoined tile's frame (what the solver's prior is on)
            rel_xy.append(yaw_matrix(-a.yaw_deg) @ (np.subtract(b.corner_m, a.corner_m)) - (L, 0.0))
            rel_yaw.append(b.yaw_deg - a.yaw_deg)
    # 2000 edges: std estimates within ~3 %; a surveyed tile is laid like any other (1.2 mm, 0.05 deg)
    assert np.std(rel_xy, axis=0) == pytest.approx([0.0012, 0.0012], rel=0.08)
    assert np.std(rel_yaw) == pytest.approx(0.05, rel=0.08)


def test_survey_as_measured_moves_only_surveyed_tiles_by_their_survey_error():
    plan = _chain(5, surveyed=("t2", "t4"))
    err = []
    for seed in range(300):
        true = true_placements(plan, seed)
        meas = survey_as_measured(plan, true, 1000 + seed)
        for p, m, t in zip(plan, meas, true):
            if p.surveyed:
                err.append(np.subtract(m.corner_m, t.corner_m))
            else:
                assert m == p  # the plan's pose, untouched
    assert np.std(err, axis=0) == pytest.approx([0.002, 0.002], rel=0.1)


def test_a_fixed_cameras_photos_share_one_true_camera():
    """The planner's extra photos <camera>.sNN (camera_id, fixed_pose): the truth has ONE camera for
    them (it did not move)."""
    from domino_grid.core.io.plan import survey_skeleton
    from domino_grid.core.io.survey import parse_survey
    from domino_grid.core.plan.leapfrog import PlanOptions, plan_site
    from domino_grid.core.sim.demo import demo_site, demo_truth

    site = demo_site()
    survey = parse_survey(
        survey_skeleton(site, plan_site(site, PlanOptions())), check_files=False, require_photos=False
    )
    extras = [c for c in survey.photos if c.fixed_pose and c.name != c.camera_id]
    assert extras
    planned = {c.name: site.camera(c.camera_id if c.fixed_pose else c.name).to_camera() for c in survey.photos}
    truth = demo_truth(survey, planned, 3)
    for c in extras:
        assert truth.cameras[c.name] is truth.cameras[c.camera_id]
