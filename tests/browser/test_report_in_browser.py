"""The report and the crew sheets in a real browser (headless Chromium): copied alone into an empty
folder (as when mailed), on a 1400 px screen and printed on A4 and Letter: no broken image, nothing
wider than the screen or the printable page, and Chromium's own PDF of it has pages."""

import shutil

import pytest

from domino_grid.core.io.survey import parse_survey
from domino_grid.core.pipeline import calibrate_survey
from domino_grid.core.report import write_report
from domino_grid.core.report.crew_sheets import crew_sheets_html
from domino_grid.core.sim.synthetic import simulated_site

#: Printable width of a page with 12 mm margins, CSS px (96 per inch): A4 210 mm, Letter 8.5 in.
MARGIN_MM = 12
PAGES = {"A4": 210.0, "Letter": 215.9}

_OVER_EDGE = """(w) => Array.from(document.querySelectorAll('body *'))
    .filter(e => { const r = e.getBoundingClientRect(); return r.width > 0 && r.right > w + 0.5; })
    .map(e => e.tagName + (e.className ? '.' + e.className : '') + ' ' + Math.round(e.getBoundingClientRect().right))"""
_BROKEN = """() => Array.from(document.images).filter(i => !i.complete || i.naturalWidth === 0).map(i => i.alt)"""


@pytest.fixture(scope="module")
def mailed(tmp_path_factory):
    """report.html of a joint survey with a check tile, and the crew sheets of a small plan, each
    copied alone into an empty folder."""
    net = simulated_site(8, seed=4, n_surveyed=3, sigma_px=0.15)
    check = [p.id for p in net.placements_nominal if p.kind == "dotted" and not p.surveyed][5]
    run = calibrate_survey(parse_survey(net.survey_dict(check_ids=[check])))
    made = write_report(tmp_path_factory.mktemp("out"), run.result, run=run)
    alone = tmp_path_factory.mktemp("mail") / "report.html"
    shutil.copy(made, alone)

    from domino_grid.core.plan.leapfrog import PlanOptions, plan_site
    from domino_grid.core.sim.sample_site import grid_site

    site = grid_site(3, 2, seed=4)
    plan = plan_site(site, PlanOptions(order="tsp"))
    sheets = tmp_path_factory.mktemp("crew") / "crew_sheets.html"
    sheets.write_text(crew_sheets_html(site, plan), encoding="utf-8")
    return {"report": alone, "crew": sheets, "steps": len(plan.steps)}


def _open(ctx, path):
    page = ctx.new_page()
    page.goto(path.as_uri())
    page.wait_for_load_state("load")
    return page


@pytest.mark.parametrize("doc", ["report", "crew"])
def test_on_a_1400_px_screen_every_image_shows_and_nothing_is_wider(browser_context, mailed, doc):
    page = _open(browser_context, mailed[doc])
    try:
        page.set_viewport_size({"width": 1400, "height": 900})
        assert page.evaluate("document.images.length") >= (5 if doc == "report" else 2 * mailed["steps"])
        assert page.evaluate(_BROKEN) == []
        assert page.evaluate("document.documentElement.scrollWidth") <= 1400
        assert page.evaluate(_OVER_EDGE, 1400) == []
        if doc == "report":  # the first screen says the verdict, the floor accuracy and the tolerance
            top = page.evaluate("document.querySelector('#verdict').getBoundingClientRect().bottom")
            text = page.inner_text("#verdict")
            assert top < 900 and text.split()[0] in ("PASS", "CHECK", "FAIL")
            assert "Floor accuracy" in text and "tolerance" in text and "check tile" in text
    finally:
        page.close()


@pytest.mark.parametrize("doc", ["report", "crew"])
@pytest.mark.parametrize("paper", sorted(PAGES))
def test_printed_nothing_is_cut_off(browser_context, mailed, doc, paper):
    width_px = int((PAGES[paper] - 2 * MARGIN_MM) / 25.4 * 96)
    page = _open(browser_context, mailed[doc])
    try:
        page.emulate_media(media="print")
        page.set_viewport_size({"width": width_px, "height": 1000})
        assert page.evaluate(_BROKEN) == []
        assert page.evaluate("document.documentElement.scrollWidth") <= width_px
        assert page.evaluate(_OVER_EDGE, width_px) == []
        pdf = page.pdf(format=paper, margin={k: f"{MARGIN_MM}mm" for k in ("top", "bottom", "left", "right")})
        assert pdf[:5] == b"%PDF-"
        n_pages = pdf.count(b"/Type /Page") - pdf.count(b"/Type /Pages")
        assert n_pages >= (2 if doc == "report" else mailed["steps"])
    finally:
        page.close()
