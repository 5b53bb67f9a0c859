"""The calibration report: every section present, one self-contained file whose embedded figures
decode, numbers that match the truth, failed cameras and missing optional inputs handled, names
escaped, labels that do not overlap and legends that match the marks drawn."""

import base64
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from domino_grid.core.errors import InputError
from domino_grid.core.io.survey import parse_survey, write_json
from domino_grid.core.pipeline import calibrate_survey
from domino_grid.core.plan.site import site_from_dict
from domino_grid.core.report import MAP_WIDTH_PX, REPORT_FILES_DIR, RESIDUAL_ARROW_FRACTION, write_report
from domino_grid.core.sim.synthetic import add_pixel_noise, oblique_camera_looking_at, rng_from
from domino_grid.core.target import GridSpec

IMG = (640, 480)
SECTIONS = (
    "verdict",
    "lights",
    "summary",
    "cameras",
    "failures",
    "residuals",
    "floor-map",
    "placements",
    "accuracy",
    "conventions",
)
SIGMA_PX = 0.1


def _survey(seed=3, n=3, fail_last=True, names=None):
    """n cameras along a row of 4x4 grids; the last one sees only 4 dots (it must fail)."""
    rng = rng_from(seed)
    entries, truth, points = [], {}, {}
    names = names or [f"cam{i:02d}" for i in range(n)]
    for i, name in enumerate(names):
        g = GridSpec(4, 4, (0.255 + 2.04 * i, 0.191), (0.0, 0.382), (0.510, 0.0))
        P = g.points_world_m()
        cam = oblique_camera_looking_at(
            P.mean(0), distance_m=3.5, elevation_deg=50, azimuth_deg=-90 + 25 * i, kappa1_per_mm2=0.003, roll_deg=2.0
        )
        uv = add_pixel_noise(cam.project(P), SIGMA_PX, rng).tolist()
        if fail_last and i == len(names) - 1:
            uv = [p if k < 4 else None for k, p in enumerate(uv)]
        entries.append(
            {
                "name": name,
                "points_px": uv,
                "image_size_px": list(IMG),
                "pixel_size_mm": [0.0074, 0.0074],
                "focal_length_mm": 6.0,
                "grid": g.to_dict(),
            }
        )
        truth[name], points[name] = cam, P
    return parse_survey({"format": "domino-survey/1", "cameras": entries, "sigma_px": SIGMA_PX}), truth, points


@pytest.fixture(scope="module")
def solved():
    survey, truth, points = _survey()
    return calibrate_survey(survey), truth, points


def _html(path: Path) -> str:
    assert path.name == "report.html" and path.is_file()
    return path.read_text(encoding="utf-8")


def _images(html: str, out: Path | None = None) -> dict[str, np.ndarray]:
    """{alt text: decoded image} of every <img>; every one is embedded (the report is one file)."""
    imgs = {}
    for src, alt in re.findall(r'<img src="([^"]+)" alt="([^"]*)"', html):
        m = re.match(r"data:image/(png|jpeg);base64,(.+)$", src)
        assert m, src[:60]  # embedded, never a link to a file
        img = cv2.imdecode(np.frombuffer(base64.b64decode(m.group(2)), np.uint8), cv2.IMREAD_COLOR)
        assert img is not None, alt
        imgs[alt] = img
    assert len(imgs) == html.count("<img "), "two figures with one alt text"
    return imgs


def _first_word(html: str) -> str:
    """The first word of the page's text (after the title line): the verdict."""
    body = re.sub(r"<[^>]+>", " ", html.split('id="verdict"', 1)[1].split(">", 1)[1])
    return body.split()[0]


def _cells(html: str, section: str, row_label: str) -> list[str]:
    """The cells after the first one of the row whose first cell ends with ``row_label``, in a section."""
    part = html[html.index(f'id="{section}"') :]
    row = re.search(r"<tr><td>(?:<span[^>]*></span>)?" + re.escape(row_label) + r"</td>(.*?)</tr>", part)
    assert row, row_label
    return re.findall(r"<td[^>]*>(.*?)</td>", row.group(1))


def test_full_report_has_every_section_and_valid_figures(tmp_path, solved):
    run, truth, points = solved
    site = site_from_dict(
        {
            "format": "domino-site/1",
            "floor_m": [[-1, -3], [7, -3], [7, 3], [-1, 3]],
            "walls_m": [[[3.0, -3.0], [3.0, -2.0]]],
            "cameras": [
                {
                    "name": "cam00",
                    "position_m": [1.0, -2.0, 2.7],
                    "look_at_m": [1.0, 1.0, 0.0],
                    "image_size_px": list(IMG),
                    "pixel_size_mm": [0.0074, 0.0074],
                    "focal_length_mm": 6.0,
                }
            ],
        }
    )
    network = {
        "placements": [
            {
                "id": f"t{k}",
                "kind": "dotted",
                "corner_m": [1.02 * k, 0.0],
                "yaw_deg": 0.0,
                "correction_mm": [0.4 * k, -0.2 * k],
                "std_m": 0.0008,
            }
            for k in range(6)
        ],
        "loop_closure": {"misfit_mm": [3.1, -1.2], "n_adjoinments": 5},
    }
    path = write_report(
        tmp_path, run.result, run=run, truth={"cameras": truth, "points_world_m": points}, network=network, site=site
    )
    html = _html(path)
    for s in SECTIONS:
        assert f'id="{s}"' in html
    imgs = _images(html)
    assert set(imgs) == {
        "residuals of cam00",
        "residuals of cam01",
        "residual histogram",
        "floor map",
        "placement corrections",
    }
    for name, img in imgs.items():
        h, w = img.shape[:2]
        assert 400 <= w <= 1200 and 200 <= h <= 1400, (name, img.shape)
        assert img.std() > 5  # something was drawn
    assert imgs["floor map"].shape[1] == MAP_WIDTH_PX
    assert not (tmp_path / REPORT_FILES_DIR).exists() and sorted(p.name for p in tmp_path.iterdir()) == ["report.html"]
    # the failed camera and its reason
    assert "only 4 points" in html and "cam02" in html
    # the achieved accuracy is reported in the same units the truth gives
    cells = _cells(html, "cameras", "cam00")
    assert cells[0] == '<span class="ok">ok</span>' and "&plusmn;" in cells[1]
    assert "largest correction 2.2 mm" in html and "misfit_mm" in html
    assert not list(tmp_path.rglob("*.tmp"))  # atomic writes leave no temporaries


def test_world_error_is_zero_against_itself_and_sees_a_shifted_camera(tmp_path, solved):
    run, _, _ = solved
    from domino_grid.core.io.exports import result_cameras

    est = result_cameras(run.result)
    html = _html(write_report(tmp_path / "a", run.result, run=run, truth=dict(est)))
    assert "mean 0.00 mm, max 0.00 mm" in html
    shifted = dict(est)
    cam = est["cam01"]
    c_true = cam.position_m + np.array([0.010, 0.0, 0.0])  # the true camera 10 mm further along +X
    shifted["cam01"] = cam.replace(t_cam_world_m=-cam.R_cam_world @ c_true)
    html = _html(write_report(tmp_path / "b", run.result, run=run, truth=shifted))
    cells = _cells(html, "accuracy", "cam01")
    assert cells[0] == "-10.0, +0.0, +0.0" and cells[1] == "10.0"
    world_mean = float(cells[6])
    assert 0.5 < world_mean < 20.0  # a moved camera maps the floor wrongly


def test_predicted_without_truth_compares_standard_deviations(tmp_path, solved):
    run, _, _ = solved
    std = run.result["cameras"][0]["std"]
    predicted = {"cam00": {"position_m": [2 * s for s in std["position_m"]], "f_mm": 2 * std["f_mm"]}}
    html = _html(write_report(tmp_path, run.result, run=run, predicted=predicted))
    assert _cells(html, "accuracy", "cam00")[2] == "0.50"  # achieved / predicted


def test_result_only_report_explains_what_is_missing(tmp_path, solved):
    run, _, _ = solved
    write_json(tmp_path / "result.json", run.result)
    html = _html(write_report(tmp_path / "r", tmp_path / "result.json"))
    for s in SECTIONS:
        assert f'id="{s}"' in html
    assert "pass the pipeline run" in html and "nothing to compare" in html
    imgs = _images(html)
    assert list(imgs) == ["floor map"]  # cameras, no dots


def test_zero_calibrated_cameras(tmp_path):
    result = {
        "format": "domino-result/1",
        "cameras": [
            {
                "name": "a",
                "status": "failed",
                "image_size_px": [640, 480],
                "error": "grid not found: 14 of 16 dots; check rows/cols",
            },
            {"name": "b", "status": "failed", "image_size_px": [640, 480], "error": None},
        ],
        "placements": [],
        "summary": {"cameras_ok": 0, "cameras_failed": 2, "rms_px": None, "time_s": 0.2},
    }
    html = _html(write_report(tmp_path, result))
    for s in SECTIONS:
        assert f'id="{s}"' in html
    assert "no camera was calibrated" in html and "grid not found: 14 of 16 dots" in html
    assert "no reason was recorded" in html and not re.findall(r"<img ", html)
    assert _first_word(html) == "FAIL"
    site = {"floor_m": [[0, 0], [4, 0], [4, 3], [0, 3]]}
    html = _html(write_report(tmp_path / "s", result, site=site, truth={}, predicted={}))
    assert set(_images(html)) == {"floor map"}


def test_names_are_escaped_and_figure_files_unique(tmp_path):
    names = ["a<b> & 'c'", "a_b_ _c_", "x"]
    survey, _, _ = _survey(seed=5, names=names, fail_last=False)
    run = calibrate_survey(survey)
    html = _html(write_report(tmp_path, run=run))
    assert "a&lt;b&gt; &amp; &#x27;c&#x27;" in html and "a<b>" not in html
    imgs = _images(html)
    assert {"residuals of a&lt;b&gt; &amp; &#x27;c&#x27;", "residuals of a_b_ _c_", "residuals of x"} <= set(imgs)


def test_bad_inputs(tmp_path, solved):
    run, truth, _ = solved
    with pytest.raises(InputError, match="domino-result/1"):
        write_report(tmp_path, {"format": "domino-site/1", "cameras": []})
    with pytest.raises(InputError, match="TsaiCamera"):
        write_report(tmp_path, run.result, truth={"cam00": "not a camera"})
    with pytest.raises(InputError, match="needs a result"):
        write_report(tmp_path)


def test_residual_vectors_point_along_the_residual_and_are_magnified(tmp_path, solved):
    """Given residuals (1, 0) px and then (0, 1) px at every dot, the blue arrows point right, then down.

    The magnification (one for every camera) is the largest 1-2-5 number <= RESIDUAL_ARROW_FRACTION *
    photo diagonal / 99th percentile of the residuals (640 x 480 drawn at scale 1: 0.07 * 800 = 56
    -> x50), so each arrow is 50 px long. The blue ink (weighted by blueness, linear in anti-aliased
    coverage) has its centroid between mid-arrow (mag / 2) and the tip, so between the two figures
    it moves by (+d, -d)."""
    run, _, _ = solved
    n = len(run.photos[0].correspondences.points_px)
    mag = 50.0
    assert RESIDUAL_ARROW_FRACTION * 800 / 1.0 >= mag > RESIDUAL_ARROW_FRACTION * 800 / 2.5
    centroids = []
    for k, vec in enumerate(([1.0, 0.0], [0.0, 1.0])):
        html = _html(
            write_report(tmp_path / str(k), run.result, run=run, network={"residuals_px": {"cam00": [vec] * n}})
        )
        assert "after the joint solve" in html and "x50 for every camera" in html
        img = _images(html)["residuals of cam00"][46 : 46 + 480, 52 : 52 + 640].astype(float)  # the photo panel
        blueness = np.clip(img[..., 0] - (img[..., 1] + img[..., 2]) / 2, 0, None)
        ys, xs = np.mgrid[: img.shape[0], : img.shape[1]]
        centroids.append(np.array([(xs * blueness).sum(), (ys * blueness).sum()]) / blueness.sum())
    d = centroids[0] - centroids[1]
    assert mag / 2 <= d[0] <= 0.7 * mag and mag / 2 <= -d[1] <= 0.7 * mag
    assert abs(d[0] + d[1]) < 0.05 * mag


def test_summary_says_the_joint_solve_fields_in_words(tmp_path, solved):
    run_, _, _ = solved
    result = dict(run_.result)
    result["summary"] = dict(
        result["summary"],
        sigma_px=0.043,
        sigma_estimated=True,
        faults=[],
        loop_closures=[
            {"placement": "t25", "adjoins": "t22", "n_adjoinments": 4, "gap_mm": [2.0, -2.0], "per_adjoinment_mm": 0.7}
        ],
        anchors=["t00"],
        warnings=["t40 is tied to nothing"],
        joint_iterations=99,
        truth={
            "n_ok": 3,
            "world_error_rms_mm": 3.0,
            "world_std_rms_mm": 2.6,
            "world_achieved_over_predicted": 1.15,
            "centre_error_rms_mm": 20.0,
            "centre_std_rms_mm": 25.0,
            "achieved_over_predicted": 0.8,
        },
    )
    placements = [
        {
            "id": "t00",
            "kind": "dotted",
            "corner_m": [0, 0],
            "yaw_deg": 0.0,
            "correction_mm": [0, 0],
            "anchor": False,
            "surveyed": True,
        }
    ]
    html = _html(write_report(tmp_path, result, run=run_, network={"placements": placements}))
    summary = html[html.index('id="summary"') : html.index('id="cameras"')]  # the appendix's solver details
    assert "0.043 px (estimated from the residuals)" in summary and "Faults excluded</td><td>none" in summary
    assert "worst: t25 against t22, 2.8 mm over 4 adjoinments" in summary
    assert "the floor plan, through 1 surveyed tile(s): t00" in summary and "t40 is tied to nothing" in summary
    assert "world error 3.0 mm RMS against a predicted 2.6 mm (ratio 1.15)" in summary
    assert "{" not in summary.split("<table")[1].split("</table>")[0]  # no raw dicts left
    assert "dotted (surveyed)" in html


def test_accuracy_section_sets_world_error_beside_its_prediction(tmp_path, solved):
    run_, truth, points = solved
    result = dict(run_.result)
    result["cameras"] = [dict(c, world_std_mm=2.0) if c["status"] == "ok" else c for c in result["cameras"]]
    html = _html(write_report(tmp_path, result, run=run_, truth={"cameras": truth, "points_world_m": points}))
    acc = html[html.index('id="accuracy"') :]
    assert "Predicted world error RMS (mm)" in acc and "World error over all dots" in acc
    assert "against a predicted 2.00 mm" in acc
