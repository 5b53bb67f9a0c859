"""The demo pipeline at small size (2 cameras, few samples): rendered photos -> grids -> joint
calibration recovers the truth within the solver's own predicted uncertainty."""

import json

import bpy
import numpy as np
import pytest


def test_small_demo_recovers_truth(addon, tmp_path, capsys):
    out = tmp_path / "demo"
    assert addon.cli.main(["demo", "--out", str(out), "--cameras", "2", "--samples", "8"]) == 0
    result = json.loads((out / "result.json").read_text())
    truth = json.loads((out / "truth.json").read_text())
    assert result["summary"]["cameras_ok"] == 2 and result["summary"]["solver"] == "joint"
    for c in result["cameras"]:
        t = truth["cameras"][c["name"]]
        err = np.array(c["position_m"]) - np.array(t["position_m"])
        std = np.array(c["std"]["position_m"])
        assert np.all(np.abs(err) < 5 * std + 0.002), (c["name"], err, std)  # within 5 sigma
        assert abs(c["f_mm"] / t["f_mm"] - 1) < 5 * c["std"]["f_mm"] / t["f_mm"] + 0.002
        assert c["rms_px"] < 0.5
    assert result["summary"]["truth"]["world_error_mean_mm"] < 20
    for f in ("calibrated.blend", "report.html", "survey.json", "plan/plan.json", "photos/cam00.png"):
        assert (out / f).is_file(), f
    # the .blend a user opens: calibrated cameras named as in result.json, planned ones <name>.planned,
    # the site, tiles per step, back-projected dots and footprints
    bpy.ops.wm.open_mainfile(filepath=str(out / "calibrated.blend"))
    names = {o.name for o in bpy.data.objects}
    for c in result["cameras"]:
        assert c["name"] in names and f"{c['name']}.planned" in names
        assert bpy.data.objects[c["name"]].data.background_images[0].image is not None
    assert any(col.name.startswith("Step ") for col in bpy.data.collections)
    # the tiles are where the joint solve put them, the surveyed ones purple
    solved = bpy.data.collections["Tiles (as solved)"]
    tiles = {o for c in solved.children_recursive for o in c.objects}
    assert len(tiles) == len(result["placements"])
    surveyed = [p["id"] for p in result["placements"] if p["surveyed"]]
    assert surveyed and all(
        tuple(bpy.data.objects[pid].color)[:3] == pytest.approx((0.63, 0.0, 0.75)) for pid in surveyed
    )
    assert {"Back-projected dots", "Footprints"} <= {col.name for col in bpy.data.collections}
    assert "Overlap heatmap" in names
    out_text = capsys.readouterr().out
    assert "world error" in out_text
    # the report: one file, the verdict first, every figure embedded, labels never overlapping,
    # one legend entry per kind of mark (data-* attributes written by core.report.html._figure)
    import re

    from domino_grid.core.report.drawing import boxes_overlap

    html = (out / "report.html").read_text()
    word = re.sub(r"<[^>]+>", " ", html.split('id="verdict"', 1)[1].split(">", 1)[1]).split()[0]
    assert word in ("PASS", "CHECK", "FAIL") and result["summary"]["verdict"] == word
    figs = re.findall(
        r'<img src="data:image/[^"]+" alt="([^"]*)"[^>]*data-label-boxes="([^"]*)" '
        r'data-legend="([^"]*)" data-marks="([^"]*)"',
        html,
    )
    assert len(figs) == html.count("<img ") >= 4
    for alt, boxes, legend, marks in figs:
        b = [tuple(int(v) for v in x.split(",")) for x in boxes.split(";") if x]
        assert set(legend.split()) == set(marks.split()), alt
        assert not any(boxes_overlap(b[i], b[j]) for i in range(len(b)) for j in range(i + 1, len(b))), alt
    assert (out / "plan" / "crew_sheets.html").is_file()
