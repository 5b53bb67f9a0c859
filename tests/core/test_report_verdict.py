"""The verdict (PASS / CHECK / FAIL against the tolerance), check tiles held out of the solve, the
per-camera flags and actions, the comparison with a previous run, and the figures' label boxes and
legends, on a synthetic joint survey (core.sim.synthetic.simulated_site) solved by the pipeline."""

import json
import re

import numpy as np
import pytest

from domino_grid import cli
from domino_grid.core.io.survey import parse_survey, write_json
from domino_grid.core.pipeline import calibrate_survey
from domino_grid.core.report import FIGURE_LIMIT, write_report
from domino_grid.core.report.drawing import boxes_overlap
from domino_grid.core.report.verdict import (
    CHECK_TILE_CONFIDENCE,
    DEFAULT_TOLERANCE_MM,
    check_fail_factor,
    decide,
    tolerance_for,
    verdict_for_run,
)
from domino_grid.core.sim.synthetic import simulated_site

SIGMA_PX = 0.15


@pytest.fixture(scope="module")
def site():
    net = simulated_site(8, seed=4, n_surveyed=3, sigma_px=SIGMA_PX)
    dotted = [p.id for p in net.placements_nominal if p.kind == "dotted" and not p.surveyed]
    return net, dotted[5]


@pytest.fixture(scope="module")
def runs(site):
    net, check = site
    plain = calibrate_survey(parse_survey(net.survey_dict()))
    held = calibrate_survey(parse_survey(net.survey_dict(check_ids=[check])))
    return plain, held


def _first_word(html: str) -> str:
    return re.sub(r"<[^>]+>", " ", html.split('id="verdict"', 1)[1].split(">", 1)[1]).split()[0]


def test_a_check_tile_is_held_out_of_the_solve_and_scored(site, runs):
    """The solve with a check tile is the solve without its measurement (identical cameras), and
    the check error is the solved pose against the measured one, within its expected size."""
    net, check = site
    plain, held = runs
    a = np.array([c["position_m"] for c in plain.result["cameras"]])
    b = np.array([c["position_m"] for c in held.result["cameras"]])
    assert np.abs(a - b).max() < 1e-9
    s = held.result["summary"]
    assert "check_error_rms_mm" not in plain.result["summary"]
    (t,) = s["check_tiles"]
    assert t["id"] == check and s["check_error_rms_mm"] == pytest.approx(t["error_rms_mm"])
    # 2 mm tape on a tile the solve knows to ~2 mm: a few mm, never tens
    assert 0.2 < t["error_rms_mm"] < 3.5 * t["expected_rms_mm"]
    solved = next(p for p in held.result["placements"] if p["id"] == check)
    assert solved["check_only"] is True and solved["surveyed"] is False
    # the error is the solved corner minus the measured one
    meas = next(p for p in net.survey_dict(check_ids=[check])["placements"] if p["id"] == check)
    assert t["dx_mm"] == pytest.approx((solved["corner_m"][0] - meas["corner_m"][0]) * 1000, abs=1e-6)


def test_check_only_needs_a_measured_tile(site):
    net, check = site
    d = net.survey_dict(check_ids=[check])
    p = next(p for p in d["placements"] if p["id"] == check)
    p["surveyed"] = False
    with pytest.raises(Exception, match="check_only.*surveyed"):
        parse_survey(d)


def test_tolerance_sources():
    assert tolerance_for(3.0, 2.0).value_mm == 3.0
    assert tolerance_for(None, 2.0).value_mm == pytest.approx(3.0) and "1.5 x" in tolerance_for(None, 2.0).source
    assert tolerance_for(None, None).value_mm == DEFAULT_TOLERANCE_MM
    with pytest.raises(ValueError):
        tolerance_for(-1.0, None)


def test_verdict_follows_the_tolerance(tmp_path, runs):
    """PASS above the floor accuracy, FAIL below it; the report's first word and its title say so."""
    _, held = runs
    floor = held.result["summary"]["world_std_rms_mm"]
    hi = verdict_for_run(held, tolerance_mm=5 * floor)
    lo = verdict_for_run(held, tolerance_mm=0.5 * floor)
    assert hi.word in ("PASS", "CHECK") and lo.word == "FAIL"
    assert any("worse than the tolerance" in r for r in lo.reasons)
    assert lo.joint_dot_std_rms_mm == pytest.approx(floor)
    for v in (hi, lo):
        html = write_report(tmp_path / v.word, held.result, run=held, verdict=v).read_text()
        assert _first_word(html) == v.word and f"<title>{v.word} - " in html
        assert re.sub(r"<[^>]+>", " ", html.split("<body>", 1)[1]).split()[0] == v.word  # the page's first word
    # the default without a plan prediction: 5 mm
    assert verdict_for_run(held).tolerance.value_mm == DEFAULT_TOLERANCE_MM


def test_a_failed_camera_fails_and_leads_the_table(tmp_path, runs):
    _, held = runs
    result = json.loads(json.dumps(held.result))
    result["cameras"][3] = {
        "name": result["cameras"][3]["name"],
        "status": "failed",
        "image_size_px": [640, 480],
        "error": "grid not found: 14 of 16 dots",
    }
    v = decide(result, tolerance_for(None, None))
    assert v.word == "FAIL" and v.cameras[0].name == result["cameras"][3]["name"] and v.cameras[0].light == "red"
    assert "grid not found" in v.actions[0]


def test_flags_say_what_to_redo(runs):
    """Excluded dots, a camera far from its planned pose, a poorly determined centre and a floor
    error beyond the tolerance in one camera's view each make it amber with an action naming it."""
    _, held = runs
    result = json.loads(json.dumps(held.result))
    cams = result["cameras"]
    names = [c["name"] for c in cams]
    result["summary"]["faults"] = [
        {"kind": "dot", "photo": names[0], "rc": [1, 2], "message": "off"},
        {"kind": "dot", "photo": names[0], "rc": [3, 3], "message": "off"},
    ]
    planned = {c["name"]: c["position_m"] for c in cams}
    planned[names[1]] = list(np.add(cams[1]["position_m"], [0.6, 0.0, 0.0]))
    cams[2]["std"]["position_m"] = [0.2, 0.2, 0.2]
    cams[4]["world_std_mm"] = 50.0
    v = decide(result, tolerance_for(None, None), planned_positions_m=planned)
    lights = {c.name: c.light for c in v.cameras}
    assert v.word == "CHECK"
    assert [lights[n] for n in names[:5]] == ["amber", "amber", "amber", "green", "amber"]
    acts = " | ".join(v.actions)
    assert f"re-shoot {names[0]}: 2 dots off" in acts
    assert f"{names[1]}: check the photo" in acts and f"{names[2]}: depth poorly determined" in acts
    assert f"{names[4]}: add a survey tile in its view" in acts
    assert [c.light for c in v.cameras][:4] == ["amber"] * 4  # worst first


def test_a_surveyed_tile_the_photos_disagree_with_is_to_be_re_measured(runs):
    _, held = runs
    result = json.loads(json.dumps(held.result))
    p = next(p for p in result["placements"] if p["surveyed"])
    p["correction_mm"] = [9.0, -6.0]
    v = decide(result, tolerance_for(None, None))
    assert f"re-measure {p['id']}" in v.actions and v.word == "CHECK"


def test_cli_summary_line_starts_with_the_verdict_and_exit_code_ignores_it(tmp_path, site, capsys):
    net, check = site
    write_json(tmp_path / "survey.json", dict(net.survey_dict(check_ids=[check]), predicted_world_error_mm=0.01))
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(tmp_path / "survey.json"), "--out", str(out), "--no-blend"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.startswith("FAIL ") and "check tiles" in line  # 1.5 x 0.01 mm: nothing passes that
    s = json.loads((out / "result.json").read_text())["summary"]
    assert s["verdict"] == "FAIL" and s["tolerance_mm"] == pytest.approx(0.015) and s["actions"]
    html = (out / "report.html").read_text()
    assert _first_word(html) == "FAIL" and "Since the previous run" not in html
    # a re-run with a stated tolerance: PASS or CHECK, and the report says what changed
    assert cli.main(["calibrate", str(tmp_path / "survey.json"), "--out", str(out), "--tolerance-mm", "50"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert line.split()[0] in ("PASS", "CHECK") and "(tolerance 50.0 mm)" in line
    html = (out / "report.html").read_text()
    assert "Since the previous run" in html and "verdict FAIL -&gt; " in html
    # bad tolerance: exit 2, one line
    assert cli.main(["calibrate", str(tmp_path / "survey.json"), "--out", str(out), "--tolerance-mm", "-3"]) == 2
    err = capsys.readouterr().err
    assert "--tolerance-mm" in err and "Traceback" not in err


def test_compare_with_previous_names_the_cameras_that_moved(tmp_path, runs):
    _, held = runs
    prev = json.loads(json.dumps(held.result))
    name = prev["cameras"][2]["name"]
    prev["cameras"][2]["position_m"] = list(np.add(prev["cameras"][2]["position_m"], [0.2, 0, 0]))
    prev["cameras"][5]["status"] = "failed"
    html = write_report(tmp_path, held.result, run=held, previous=prev).read_text()
    part = html[html.index('id="changes"') :]
    assert f"{name}</td><td>centre moved 200 mm" in part and "failed -&gt; ok" in part


def _figure_meta(html: str) -> list[tuple[str, list, set, set]]:
    out = []
    for alt, boxes, legend, marks in re.findall(
        r'<img src="data:[^"]+" alt="([^"]*)" width="\d+" height="\d+" data-label-boxes="([^"]*)" '
        r'data-legend="([^"]*)" data-marks="([^"]*)"',
        html,
    ):
        b = [tuple(int(v) for v in x.split(",")) for x in boxes.split(";") if x]
        out.append((alt, b, set(legend.split()), set(marks.split())))
    assert len(out) == html.count("<img ")
    return out


def test_labels_never_overlap_and_legends_match_the_marks(tmp_path, runs):
    """Every figure: no two placed label boxes overlap; one legend entry per kind of mark drawn."""
    _, held = runs
    html = write_report(tmp_path, held.result, run=held).read_text()
    figs = _figure_meta(html)
    assert {"floor map", "placement corrections"} <= {a for a, *_ in figs}
    for alt, boxes, legend, marks in figs:
        assert legend == marks, alt
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                assert not boxes_overlap(boxes[i], boxes[j]), (alt, boxes[i], boxes[j])
    floor = next(f for f in figs if f[0] == "floor map")
    assert len(floor[1]) == len(held.result["cameras"])  # every camera labelled
    assert {"check", "surveyed", "cam_ellipse", "tile_ellipse", "heat"} <= floor[3]


def test_many_cameras_draw_the_flagged_and_the_worst_few(tmp_path):
    net = simulated_site(FIGURE_LIMIT + 6, seed=9, n_surveyed=4, sigma_px=SIGMA_PX, shape="corridor")
    run = calibrate_survey(parse_survey(net.survey_dict()))
    html = write_report(tmp_path / "a", run.result, run=run).read_text()
    n = len(re.findall(r'alt="residuals of ', html))
    assert 6 <= n <= FIGURE_LIMIT and "--all-figures" in html
    html = write_report(tmp_path / "b", run.result, run=run, all_figures=True).read_text()
    assert len(re.findall(r'alt="residuals of ', html)) == FIGURE_LIMIT + 6


def test_a_joint_solve_that_did_not_converge_is_not_a_pass(runs):
    _, held = runs
    r = json.loads(json.dumps(held.result))
    tol = tolerance_for(100.0, None)
    assert decide(r, tol).word == "PASS"
    r["summary"]["joint_converged"] = False
    v = decide(r, tol)
    assert v.word == "CHECK" and any("before converging" in x for x in v.reasons)


def _with_checks(result: dict, errors_mm: list[float], tape_mm: float) -> dict:
    r = json.loads(json.dumps(result))
    s = r["summary"]
    s["check_tiles"] = [
        {"id": f"chk{i}", "error_rms_mm": e, "expected_rms_mm": tape_mm, "measurement_rms_mm": tape_mm}
        for i, e in enumerate(errors_mm)
    ]
    s["check_error_rms_mm"] = float(np.sqrt(np.mean(np.square(errors_mm))))
    s["check_measurement_rms_mm"] = tape_mm
    return r


def test_check_tiles_fail_only_when_they_show_the_floor_worse(runs):
    """One check tile a little above sqrt(T^2 + M^2) is CHECK (a 2-D error of that RMS exceeds it in
    37 % of draws); beyond the 95 % quantile for its count it is FAIL; four tiles tell more."""
    _, held = runs
    T, M = 4.0, 2.8
    tol = tolerance_for(T, None)
    B = float(np.hypot(T, M))
    assert check_fail_factor(1) == pytest.approx(np.sqrt(5.991 / 2), rel=1e-3)  # chi2_0.95(2) = 5.991
    assert check_fail_factor(4) == pytest.approx(np.sqrt(15.507 / 8), rel=1e-3)  # chi2_0.95(8) = 15.507
    floor = held.result["summary"]["world_std_rms_mm"]
    assert floor < T  # the floor itself passes: only the check tiles decide below
    near = decide(_with_checks(held.result, [1.1 * B], M), tol)
    assert near.word == "CHECK" and near.check_bound_mm == pytest.approx(B)
    assert any("re-measure the check tiles or add more" in r for r in near.reasons)
    assert near.check_fail_mm == pytest.approx(B * check_fail_factor(1))
    far = decide(_with_checks(held.result, [1.8 * B], M), tol)
    assert far.word == "FAIL" and any("the floor is worse than the tolerance" in r for r in far.reasons)
    four = decide(_with_checks(held.result, [1.5 * B] * 4, M), tol)  # 1.5 B on four tiles: beyond 1.39 B
    assert four.word == "FAIL"
    assert decide(_with_checks(held.result, [0.9 * B], M), tol).check_fail_mm is not None


@pytest.mark.parametrize("n_tiles", [1, 3])
def test_check_tiles_fail_a_floor_at_the_tolerance_at_the_stated_rate(n_tiles):
    """Draw check-tile errors for a floor exactly at the tolerance (isotropic 2-D, RMS length
    sqrt(T^2 + M^2)): the FAIL rate is 1 - CHECK_TILE_CONFIDENCE within the binomial spread."""
    rng = np.random.default_rng(20261221 + n_tiles)
    B, draws = 5.0, 20000
    e = rng.normal(0.0, B / np.sqrt(2.0), size=(draws, n_tiles, 2))
    C = np.sqrt(np.mean(np.sum(e**2, axis=2), axis=1))
    rate = float(np.mean(C > B * check_fail_factor(n_tiles)))
    p = 1.0 - CHECK_TILE_CONFIDENCE
    assert abs(rate - p) < 4.0 * np.sqrt(p * (1 - p) / draws)
