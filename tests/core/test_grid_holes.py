"""A grid with one or two dots missing (cut by the photo's border or hidden): GridFinderOptions.max_missing,
the pipeline's default (the camera solved from the others, the missing dots named in its warnings) and
find-grid --max-missing (null in points_px, ``missing``). Photos from core.sim.synthetic (seeded)."""

import json

import cv2
import numpy as np
import pytest

from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid
from domino_grid.core.errors import InputError
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS, cut_dot_photo, grid_photo, occluded_photo

HOLES = GridFinderOptions(max_missing=2)
#: The present dots' error against the truth on the clean condition: the whole photo's finder error
#: there is <= 0.02 px (its noise and blur, max over a photo); a cut dot's neighbours lose part of
#: their ring, an occluder's may reach into it (measured <= 0.03 px, bench/grid_holes.py): 3x that.
CUT_TOL_PX = 0.06
OCCLUDED_TOL_PX = 0.06


def _photo(seed, rows=4, cols=5, condition="clean"):
    return grid_photo(rows, cols, PHOTO_CONDITIONS[condition], rng=seed)


def _symmetries(T):
    out = [T, T[::-1], T[:, ::-1], T[::-1, ::-1]]
    if T.shape[0] == T.shape[1]:
        out += [np.transpose(t, (1, 0, 2)) for t in out]
    return out


def _match(det, truth_px, rows, cols):
    """(per-dot error px with NaN at the detection's missing dots, the truth's index of each dot)
    under the grid symmetry that fits best."""
    P = det.points_px.reshape(rows, cols, 2)
    idx = np.arange(rows * cols).reshape(rows, cols)
    best = None
    for t, i in zip(_symmetries(truth_px.reshape(rows, cols, 2)), _symmetries(idx[..., None])):
        if t.shape != P.shape:
            continue
        e = np.linalg.norm(t - P, axis=2).ravel()
        if best is None or np.nanmax(e) < np.nanmax(best[0]):
            best = (e, i.reshape(-1))
    return best


def test_a_dot_cut_by_the_border_is_found_missing_and_the_others_at_the_truth():
    h = cut_dot_photo(_photo(2), "bottom")
    assert h is not None and h.missing.sum() == 1
    refused = find_grid(h.image, 4, 5)
    assert not refused.found and "found 19 of 20 dots" in refused.reason
    det = find_grid(h.image, 4, 5, options=HOLES)
    assert det.found, det.reason
    assert det.missing.sum() == 1 and det.diagnostics.n_dots_found == 19
    err, truth_idx = _match(det, h.points_px, 4, 5)
    k = int(np.flatnonzero(det.missing)[0])
    assert truth_idx[k] == int(np.flatnonzero(h.missing)[0])  # the missing dot is the one cut
    assert np.all(np.isnan(det.points_px[k])) and np.isnan(det.sigma_px[k]) and det.quality[k] == 0.0
    assert np.nanmax(err) < CUT_TOL_PX
    r, c = divmod(k, 5)
    assert det.diagnostics.missing_note == f"dot ({r}, {c}) not found (outside the photo)"


@pytest.mark.parametrize("seed", [2, 6])
def test_a_missing_left_most_dot_keeps_the_order(seed):
    p = _photo(seed)
    whole = find_grid(p.image, 4, 5)
    h = cut_dot_photo(p, "left")
    assert whole.found and h is not None
    det = find_grid(h.image, 4, 5, options=HOLES)
    assert det.found, det.reason
    # dot (0, 0) is the left-most corner (its predicted position): the whole photo's order, dot by dot
    assert np.flatnonzero(det.missing).tolist() == [0]
    shifted = whole.points_px - np.array(h.offset_px, float)
    err = np.linalg.norm(det.points_px - shifted, axis=1)
    assert np.nanmax(err) < CUT_TOL_PX


def test_an_occluded_interior_dot_is_found_missing():
    p = _photo(3)
    k = 1 * 5 + 2  # an interior dot
    h = occluded_photo(p, [k], rng=3)
    assert not find_grid(h.image, 4, 5).found
    det = find_grid(h.image, 4, 5, options=HOLES)
    assert det.found, det.reason
    err, truth_idx = _match(det, h.points_px, 4, 5)
    assert truth_idx[np.flatnonzero(det.missing)].tolist() == [k]
    assert np.nanmax(err) < OCCLUDED_TOL_PX
    assert det.diagnostics.missing_note.endswith("not found (hidden)")


def test_an_occluder_read_as_the_dot_is_doubtful_with_a_std_that_covers_it():
    """A large turned occluder over corner dot (0, 0) (bench/grid_holes.py's "large occluder", seed 22) is
    read as the dot, 2 px off: under the limit a lens or a curled sheet needs (3 % of the spacing), but
    its neighbours are off by the noise alone. It is flagged doubtful with its residual as its std, in
    both modes; no other dot is."""
    p = _photo(10_022, rows=6, cols=4)
    h = occluded_photo(p, [0], rng=22, scale=1.6, turn=True)
    for options in (GridFinderOptions(), HOLES):
        det = find_grid(h.image, 6, 4, options=options)
        assert det.found and not det.missing.any(), det.reason
        err, truth_idx = _match(det, h.points_px, 6, 4)
        k = int(np.argmax(err))
        assert truth_idx[k] == 0 and err[k] > 1.0  # the occluded dot, read off
        assert det.doubtful[k] and det.sigma_px[k] > err[k] / 3, (k, np.flatnonzero(det.doubtful), err[k])
        others = np.arange(24) != k
        assert not det.doubtful[others].any() and np.max(err[others]) < OCCLUDED_TOL_PX


def test_three_missing_dots_keep_todays_refusal():
    h = occluded_photo(_photo(3), [6, 8, 12], rng=3)
    today = find_grid(h.image, 4, 5)
    det = find_grid(h.image, 4, 5, options=HOLES)
    assert not today.found and not det.found
    assert det.reason == today.reason and "found 17 of 20 dots" in det.reason


def test_a_larger_lattice_with_a_hole_is_still_refused():
    for seed in range(3):
        p = _photo(seed, 3, 4, "extra_tiles")
        h = occluded_photo(p, [5], rng=seed)
        det = find_grid(h.image, 3, 4, options=HOLES)
        assert not det.found, f"seed {seed}: a grid returned from a photo of more tiles than asked"


def test_max_missing_0_is_todays_refusal_and_the_option_is_checked():
    h = cut_dot_photo(_photo(2), "left")
    det = find_grid(h.image, 4, 5, options=GridFinderOptions(max_missing=0))
    assert not det.found and det.reason.startswith("found 19 of 20 dots")
    with pytest.raises(InputError, match="max_missing must be 0 to 4"):
        GridFinderOptions(max_missing=5)
    with pytest.raises(InputError, match="whole number"):
        GridFinderOptions(max_missing=1.5)
    with pytest.raises(InputError, match="production method"):
        GridFinderOptions(max_missing=1, method="paper")


def test_a_whole_grid_is_unchanged_by_max_missing():
    p = _photo(4)
    a, b = find_grid(p.image, 4, 5), find_grid(p.image, 4, 5, options=HOLES)
    assert a.found and b.found and not b.missing.any()
    assert np.array_equal(a.points_px, b.points_px)
    assert "missing" not in b.to_dict() and a.to_dict()["points_px"] == b.to_dict()["points_px"]


def test_calibrate_solves_a_photo_with_a_cut_dot_and_names_it(tmp_path):
    from domino_grid.core.io.survey import load_survey
    from domino_grid.core.pipeline import PipelineOptions, calibrate_survey

    h = cut_dot_photo(_photo(2), "bottom")
    img = tmp_path / "cam01.png"
    cv2.imwrite(str(img), h.image)
    path = tmp_path / "survey.json"
    path.write_text(json.dumps(h.survey_dict(img)))
    run = calibrate_survey(load_survey(path), PipelineOptions())
    (o,) = run.photos
    assert o.status == "ok", o.error
    assert o.n_points == 19
    (w,) = [w for w in o.warnings if "not found" in w]
    assert w.endswith("not found (outside the photo): solved from 19 of 20")
    # the camera where the truth has it: a few mm at 19 dots of this small photo
    err_mm = 1e3 * np.linalg.norm(o.camera.position_m - h.source.camera.position_m)
    assert err_mm < 50.0
    assert any(w in x for x in run.result["summary"]["warnings"])  # "cam01: dot ... solved from 19 of 20"
    (cam,) = run.result["cameras"]
    assert w in cam["warnings"]
    from domino_grid.core.report import write_report

    html = write_report(tmp_path / "report", run=run).read_text()
    assert "solved from 19 of 20" in html  # the report lists the camera's warning
    refused = calibrate_survey(load_survey(path), PipelineOptions(max_missing=0))
    assert refused.photos[0].status == "failed" and "found 19 of 20 dots" in refused.photos[0].error
    # and says what to change: the dot it lacks and the option that takes it
    assert refused.photos[0].error.endswith(
        "not found (outside the photo); to solve from the others allow 1 missing dot: "
        "--max-missing 1 (the Calibrate panel's Missing Dots)"
    ), refused.photos[0].error


def test_find_grid_max_missing_writes_null_and_missing(tmp_path, capsys):
    from domino_grid.cli import main

    h = cut_dot_photo(_photo(2), "left")
    img = tmp_path / "cut.png"
    cv2.imwrite(str(img), h.image)
    out = tmp_path / "grid.json"
    assert main(["find-grid", str(img), "--rows", "4", "--cols", "5", "--json", str(out)]) == 1
    today = json.loads(out.read_text())
    assert today["found"] is False and "missing" not in today
    assert today["reason"].endswith("allow 1 missing dot: --max-missing 1"), today["reason"]  # what to change
    assert main(["find-grid", str(img), "--rows", "4", "--cols", "5", "--max-missing", "2", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["found"] is True and d["missing"] == [[0, 0]]
    assert d["points_px"][0] is None and all(len(p) == 2 for p in d["points_px"][1:])
    assert d["sigma_px"][0] is None and len(d["points_px"]) == 20
    assert main(["find-grid", str(img), "--rows", "4", "--cols", "5", "--max-missing", "9"]) == 2
    assert "--max-missing must be 0 to 4" in capsys.readouterr().err


def test_the_limits_agree():
    from domino_grid.commands import calibrate
    from domino_grid.commands import find_grid as command
    from domino_grid.core.detect import detection
    from domino_grid.core.pipeline import PipelineOptions

    assert command.MAX_MISSING_LIMIT == calibrate.MAX_MISSING_LIMIT == detection.MAX_MISSING_LIMIT
    assert calibrate.MAX_MISSING == PipelineOptions().max_missing


def test_the_panels_find_grid_previews_a_grid_with_a_cut_dot(tmp_path):
    """Find Grid (core.calib.session.find_photo_grids, as calibrate finds it): found, the missing dot
    named in the row's message, the preview drawn around it, the grid JSON with null + missing."""
    from domino_grid.core.calib.session import find_photo_grids

    h = cut_dot_photo(_photo(2), "bottom")
    img = tmp_path / "cam01.png"
    cv2.imwrite(str(img), h.image)
    (g,) = find_photo_grids(h.survey_dict(img), tmp_path / "previews")
    assert g.found and "not found (outside the photo)" in g.message, g.message
    assert np.isnan(g.points_px).any(axis=1).sum() == 1
    d = json.loads(g.grid_json.read_text())
    assert len(d["missing"]) == 1 and d["points_px"].count(None) == 1
    preview = cv2.imread(str(g.preview))
    assert preview is not None and preview.shape[:2] == h.image.shape[:2]
