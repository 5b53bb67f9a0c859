"""`calibrate` end to end on measured points (no photos): result.json fields, exit codes, batch."""

import json

import numpy as np
import pytest

from domino_grid import cli
from domino_grid.core.sim.synthetic import add_pixel_noise, random_oblique_view

SIGMA_PX = 0.1


def _survey(tmp_path, n=3, *, seed=0, break_one=False, name="survey.json"):
    cams, truth = [], {}
    for i in range(n):
        v = random_oblique_view(seed * 10 + i, rows=4, cols=6, kappa1_range_per_mm2=(0.0, 0.004))
        uv = add_pixel_noise(v.points_px, SIGMA_PX, seed * 10 + i + 100)
        if break_one and i == 1:
            uv[:] = uv[0]  # every dot at one pixel: unsolvable
        cams.append(
            {
                "name": f"cam{i:02d}",
                "points_px": uv.tolist(),
                "image_size_px": [640, 480],
                "pixel_size_mm": [0.0074, 0.0074],
                "focal_length_mm": 6.0,
                "grid": v.grid.to_dict(),
            }
        )
        truth[f"cam{i:02d}"] = v.camera
    p = tmp_path / name
    p.write_text(json.dumps({"format": "domino-survey/1", "cameras": cams}))
    return p, truth


def test_calibrate_writes_contract_result(tmp_path, capsys):
    survey, truth = _survey(tmp_path)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--no-blend", "--quiet"]) == 0
    r = json.loads((out / "result.json").read_text())
    assert r["format"] == "domino-result/1" and r["summary"]["cameras_ok"] == 3
    for c in r["cameras"]:
        for key in (
            "name",
            "status",
            "image_size_px",
            "error",
            "model",
            "f_mm",
            "kappa1_per_mm2",
            "principal_point_px",
            "sx",
            "R_cam_world",
            "t_cam_world_m",
            "position_m",
            "K_px",
            "rms_px",
            "max_px",
            "n_points",
            "std",
            "blender_matrix_world",
        ):
            assert key in c, key
        t = truth[c["name"]]
        err_m = np.linalg.norm(np.array(c["position_m"]) - t.position_m)
        std_m = np.linalg.norm(c["std"]["position_m"])
        assert err_m < 5 * std_m + 1e-6  # within 5 sigma of the predicted std
        assert 0.5 * SIGMA_PX < c["rms_px"] < 2.0 * SIGMA_PX  # residuals reflect the injected noise
        M = np.array(c["blender_matrix_world"])
        np.testing.assert_allclose(M[:3, 3], c["position_m"], atol=1e-12)
    assert "3/3 cameras calibrated" in capsys.readouterr().out


def test_failed_camera_exit_1_and_rest_solved(tmp_path, capsys):
    survey, _ = _survey(tmp_path, break_one=True)
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--no-blend", "--quiet"]) == 1
    r = json.loads((out / "result.json").read_text())
    status = {c["name"]: c["status"] for c in r["cameras"]}
    assert status == {"cam00": "ok", "cam01": "failed", "cam02": "ok"}
    bad = next(c for c in r["cameras"] if c["status"] == "failed")
    assert bad["error"] and "cam01: failed" in capsys.readouterr().err


def test_bad_survey_exit_2_one_line(tmp_path, capsys):
    p = tmp_path / "s.json"
    p.write_text(json.dumps({"format": "domino-survey/1", "cameras": [{"name": "a"}]}))
    assert cli.main(["calibrate", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "s.json" in err and "cameras[0]" in err and "Traceback" not in err
    assert not (tmp_path / "o" / "result.json").exists()


def test_batch_of_surveys(tmp_path, capsys):
    s1, _ = _survey(tmp_path, n=2, seed=1, name="site_a.json")
    s2, _ = _survey(tmp_path, n=2, seed=2, name="site_b.json")
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(s1), str(s2), "--out", str(out), "--no-blend", "--quiet"]) == 0
    assert (out / "site_a" / "result.json").is_file() and (out / "site_b" / "result.json").is_file()
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "cameras calibrated" in ln]
    assert len(lines) == 2


@pytest.mark.parametrize("argv", [["calibrate"], ["calibrate", "x.json"], ["calibrate", "--out", "o"]])
def test_usage_errors(argv, capsys):
    assert cli.main(argv) == 2
    assert "Traceback" not in capsys.readouterr().err


def test_timing_flag_prints_a_breakdown_of_the_joint_solve_and_outputs(tmp_path, capsys):
    from domino_grid.core.io.survey import write_json
    from domino_grid.core.sim.synthetic import simulated_site

    net = simulated_site(6, seed=2, shape="corridor", sigma_px=SIGMA_PX)
    survey = tmp_path / "survey.json"
    write_json(survey, net.survey_dict())
    out = tmp_path / "out"
    assert cli.main(["calibrate", str(survey), "--out", str(out), "--no-blend", "--quiet", "--timing"]) == 0
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("timing ")]
    assert len(lines) == 1
    t = json.loads(lines[0][len("timing ") :])
    for key in ("read", "per_camera", "joint", "result", "verdict", "photos", "result_json", "report", "total"):
        assert t[key] >= 0.0, key
    assert {"mvsc", "mvmc", "faults", "final", "covariance"} <= set(t["joint_phases"])
    assert sum(t["joint_phases"].values()) <= t["joint"] + 1e-3
    assert t["per_camera"] + t["joint"] + t["report"] <= t["total"] + 1e-3
