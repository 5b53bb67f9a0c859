"""Crew sheets: every tile labelled with its id (new ones with their lay order), the map zoomed on the
step's working area, labels that never overlap, one legend entry per kind of mark drawn, survey tiles
measured from two named walls with boxes for the measurements, one printed page per step."""

import dataclasses
import re

import numpy as np
import pytest

from domino_grid.core.plan.leapfrog import PlanOptions, plan_site
from domino_grid.core.report.crew_sheets import (
    crew_map,
    crew_sheets_html,
    render_crew_sheet,
    site_walls,
    survey_distances,
)
from domino_grid.core.report.drawing import boxes_overlap
from domino_grid.core.sim.sample_site import grid_site


@pytest.fixture(scope="module")
def planned():
    site = grid_site(3, 2, seed=4)
    plan = plan_site(site, PlanOptions(order="tsp"))
    k = next(k for k, s in enumerate(plan.steps) if s.moves and s.cameras)
    survey_id = plan.steps[k].moves[0][0]
    plan = dataclasses.replace(
        plan,
        placements=tuple(
            dataclasses.replace(p, surveyed=True, sigma_m=0.002) if p.id == survey_id else p for p in plan.placements
        ),
    )
    return site, plan, k, survey_id


def test_every_tile_is_labelled_and_labels_never_overlap(planned):
    site, plan, _, _ = planned
    for k, st in enumerate(plan.steps):
        fig = crew_map(site, plan, k)
        texts = [t for t, _ in fig.labels]
        for j, (pid, _) in enumerate(st.moves):
            assert f"{pid} ({j + 1})" in texts, (k, pid)  # id and lay order
        boxes = [b for _, b in fig.labels]
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not boxes_overlap(boxes[i], boxes[j]), (k, fig.labels[i], fig.labels[j])
        assert set(fig.legend) == set(fig.marks), k
        if st.cameras:
            assert {"cam", "grid"} <= fig.marks and all(n in texts for n in st.cameras)


def test_the_map_is_zoomed_on_the_working_area(planned):
    site, plan, k, _ = planned
    zoomed = render_crew_sheet(site, plan, k)
    whole = render_crew_sheet(site, plan, k, min_px_per_m=0.0)
    from domino_grid.core.report.crew_sheets import _NEW_BGR

    def orange(img):
        return int(np.all(img == np.array(_NEW_BGR, np.uint8), axis=2).sum())

    assert orange(zoomed) > 1.5 * orange(whole)


def test_survey_tiles_are_measured_from_two_named_walls(planned):
    site, plan, k, sid = planned
    p = next(p for p in plan.placements if p.id == sid)
    walls = {w.name: w for w in site_walls(site)}
    dist = survey_distances(p, plan.target, list(walls.values()))
    assert len(dist) == 3 and dist[0][1] != dist[1][1]
    for _what, wname, d in dist[:2]:  # the reference corner's perpendicular distance to each named wall
        w = walls[wname]
        t = w.b - w.a
        n = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        assert d == pytest.approx(abs(np.dot(np.asarray(p.corner_m) - w.a, n)))
    html = crew_sheets_html(site, plan)
    assert html.count('<section class="sheet"') == len(plan.steps)
    page = html.split(f'id="step-{k}"', 1)[1].split("</section>", 1)[0]
    assert page.count('<td class="box"></td>') == 3 and dist[0][1] in page and "Measured (m)" in page
    assert not re.findall(r'<img src="(?!data:)', html)  # every image embedded


def test_plan_writes_the_crew_sheet_document_and_its_predicted_world_error(tmp_path, capsys):
    """`plan` writes crew_sheets.html and the survey's predicted_world_error_mm (calibrate's default
    tolerance is 1.5x it)."""
    import json

    from domino_grid.cli import main
    from domino_grid.core.plan.site import save_site

    site_path = save_site(grid_site(2, 1, seed=3), tmp_path / "site.json")
    assert main(["plan", str(site_path), "--out", str(tmp_path / "out"), "--no-coverage"]) == 0
    survey = json.loads((tmp_path / "out" / "survey.json").read_text())
    assert 0.0 < survey["predicted_world_error_mm"] < 100.0
    html = (tmp_path / "out" / "crew_sheets.html").read_text()
    assert html.count('<section class="sheet"') == len(
        json.loads((tmp_path / "out" / "plan.json").read_text())["steps"]
    )
