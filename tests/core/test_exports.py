"""OpenCV YAML and COLMAP text exports: round trips, pixel conventions, best-fit tolerances, bad files.

Projections are checked against independent implementations: ``cv2.projectPoints`` for OpenCV and a
COLMAP OPENCV projector written here from COLMAP's documentation ((0, 0) at the top-left pixel's
corner), never against the exporter's own helpers.
"""

import json
import os

import cv2
import numpy as np
import pytest

from domino_grid.core.errors import InputError
from domino_grid.core.geometry.camera_model import TsaiCamera
from domino_grid.core.geometry.transforms import rotvec_to_matrix
from domino_grid.core.io.exports import (
    COLMAP_PIXEL_OFFSET_PX,
    export_colmap_text,
    export_opencv_yaml,
    import_colmap_text,
    import_opencv_yaml,
    imported_result,
    opencv_distort_normalized,
    opencv_fit_error_px,
    opencv_radial_fit,
    quaternion_to_rotation,
    result_cameras,
    rotation_to_quaternion,
    tsai_from_opencv,
)
from domino_grid.core.io.survey import parse_survey
from domino_grid.core.pipeline import calibrate_survey
from domino_grid.core.sim.synthetic import add_pixel_noise, oblique_camera_looking_at, rng_from
from domino_grid.core.target import GridSpec

IMG = (640, 480)
PIX = (0.0074, 0.0074)
#: Exact round trips: float64 text (17 significant digits) and pose arithmetic only.
EXACT_PX = 1e-6


def _cameras(k1_values, pp=(322.25, 236.75)):
    return [
        oblique_camera_looking_at(
            (0.3 * i, 0.2, 0.0),
            distance_m=3.5 + 0.3 * i,
            elevation_deg=45 + 5 * i,
            azimuth_deg=-90 + 40 * i,
            kappa1_per_mm2=k1,
            principal_point_px=pp,
            roll_deg=2.0 - i,
            pixel_size_mm=PIX,
            image_size_wh=IMG,
        )
        for i, k1 in enumerate(k1_values)
    ]


def _result(cams, failed=("broken",)):
    """A domino-result/1 dict as core.pipeline.camera_result_dict writes it (plus failed cameras)."""
    entries = []
    for i, cam in enumerate(cams):
        d = {"name": f"cam {i:02d}", "status": "ok", "error": None}
        d.update(cam.to_dict())
        d["opencv_dist"] = cam.to_opencv()[1].tolist()
        d["rms_px"] = 0.1
        entries.append(d)
    for name in failed:
        entries.append(
            {"name": name, "status": "failed", "image_size_px": list(IMG), "error": "grid not found: 14 of 16 dots"}
        )
    return {
        "format": "domino-result/1",
        "cameras": entries,
        "placements": [],
        "summary": {"cameras_ok": len(cams), "cameras_failed": len(failed), "rms_px": 0.1, "time_s": 0.1},
    }


def _world_points(cam: TsaiCamera, n=12):
    """Floor points (N, 3) whose images cover the whole photo of ``cam`` (corners included)."""
    w, h = cam.image_size_wh
    uu, vv = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, n))
    P = cam.backproject_to_plane(np.column_stack([uu.ravel(), vv.ravel()]), 0.0)
    return P[np.all(np.isfinite(P), axis=1)]


def _cv_project(P, K, dist, R, t):
    rvec = cv2.Rodrigues(np.asarray(R, float))[0]
    uv, _ = cv2.projectPoints(
        np.asarray(P, float).reshape(-1, 1, 3),
        rvec,
        np.asarray(t, float).reshape(3, 1),
        np.asarray(K, float),
        np.asarray(dist, float).ravel(),
    )
    return uv.reshape(-1, 2)


def _colmap_project(P, params, q_wxyz, t):
    """COLMAP's OPENCV model (src/colmap/sensor/models.h), returning COLMAP pixel coordinates."""
    fx, fy, cx, cy, k1, k2, p1, p2 = params
    w, x, y, z = np.asarray(q_wxyz, float) / np.linalg.norm(q_wxyz)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    pc = P @ R.T + np.asarray(t, float)
    u, v = pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2]
    r2 = u * u + v * v
    radial = k1 * r2 + k2 * r2 * r2
    du = u * radial + 2 * p1 * u * v + p2 * (r2 + 2 * u * u)
    dv = v * radial + 2 * p2 * u * v + p1 * (r2 + 2 * v * v)
    return np.column_stack([fx * (u + du) + cx, fy * (v + dv) + cy])


def _read_colmap(dirpath):
    cams, imgs = {}, []
    for line in open(os.path.join(dirpath, "cameras.txt")):
        if line.strip() and not line.startswith("#"):
            it = line.split()
            cams[int(it[0])] = (it[1], int(it[2]), int(it[3]), [float(v) for v in it[4:]])
    lines = open(os.path.join(dirpath, "images.txt")).read().splitlines()
    k = 0
    while k < len(lines):
        if not lines[k].strip() or lines[k].startswith("#"):
            k += 1
            continue
        it = lines[k].split()
        imgs.append(
            (int(it[0]), [float(v) for v in it[1:5]], [float(v) for v in it[5:8]], int(it[8]), it[9], lines[k + 1])
        )
        k += 2
    return cams, imgs


@pytest.fixture(scope="module")
def pipeline_result():
    """A real result: calibrate_survey on synthetic measured dots (kappa1 != 0, noise 0.1 px)."""
    rng = rng_from(11)
    entries = []
    for i, cam in enumerate(_cameras([0.004, 0.002, -0.001], pp=None)):
        g = GridSpec(4, 5, (0.3 * i - 1.0, 0.2 - 0.573), (0.0, 0.382), (0.510, 0.0))
        uv = add_pixel_noise(cam.project(g.points_world_m()), 0.1, rng)
        entries.append(
            {
                "name": f"cam{i:02d}",
                "points_px": uv.tolist(),
                "image_size_px": list(IMG),
                "pixel_size_mm": list(PIX),
                "focal_length_mm": 6.0,
                "grid": g.to_dict(),
            }
        )
    run = calibrate_survey(parse_survey({"format": "domino-survey/1", "cameras": entries}))
    assert run.result["summary"]["cameras_ok"] == 3
    return run.result


# ----------------------------------------------------------------------------- OpenCV model helpers
def test_opencv_distortion_model_matches_cv2_project_points():
    rng = rng_from(1)
    xy = rng.uniform(-0.6, 0.6, (50, 2))
    for dist in ([0.1, -0.05, 0.001, -0.002, 0.01], [-0.2, 0.03, 0.0, 0.0, 0.0, 0.01, 0.002, -0.001]):
        P = np.column_stack([xy, np.ones(len(xy))])
        K = np.eye(3)
        ref = _cv_project(P, K, dist, np.eye(3), np.zeros(3))
        np.testing.assert_allclose(opencv_distort_normalized(xy, dist), ref, atol=1e-12)


@pytest.mark.parametrize("k1", [0.004, -0.003])
def test_radial_fit_minimises_pixel_error_and_bounds_projection(k1):
    cam = _cameras([k1])[0]
    _, d_factor = cam.to_opencv()
    d3 = opencv_radial_fit(cam, 3)
    rms_factor, _ = opencv_fit_error_px(cam, d_factor)
    rms3, max3 = opencv_fit_error_px(cam, d3)
    # linear least squares of the pixel error on the same sample grid: never worse in RMS
    assert rms3 <= rms_factor * (1 + 1e-9)
    rms2, max2 = opencv_fit_error_px(cam, opencv_radial_fit(cam, 2))
    assert max3 <= max2 and max2 < 0.05  # two terms suffice for this lens (<< 0.1 px noise)
    # the error bound holds for cv2.projectPoints of points anywhere in the photo
    P = _world_points(cam)
    err = np.hypot(*(_cv_project(P, cam.K_px, d3, cam.R_cam_world, cam.t_cam_world_m) - cam.project(P)).T)
    assert err.max() <= max3 * 1.05 + 1e-9


def test_radial_fit_is_zero_without_distortion():
    cam = _cameras([0.0])[0]
    assert not np.any(opencv_radial_fit(cam, 2))
    assert opencv_fit_error_px(cam, np.zeros(5)) == (0.0, 0.0)


def test_tsai_from_opencv_recovers_the_camera():
    cam = _cameras([0.004])[0]
    dist = opencv_radial_fit(cam, 3)
    back, err = tsai_from_opencv(cam.K_px, dist, IMG, cam.R_cam_world, cam.t_cam_world_m, pixel_size_mm=PIX)
    assert back.kappa1_per_mm2 == pytest.approx(cam.kappa1_per_mm2, rel=1e-3)
    assert back.f_mm == pytest.approx(cam.f_mm, rel=1e-12)
    P = _world_points(cam)
    e = np.hypot(*(back.project(P) - cam.project(P)).T)
    assert e.max() < 0.01 and err < 0.01
    with pytest.raises(ValueError, match="skew"):
        K = cam.K_px.copy()
        K[0, 1] = 3.0
        tsai_from_opencv(K, dist, IMG, cam.R_cam_world, cam.t_cam_world_m)


@pytest.mark.parametrize("seed", range(4))
def test_quaternion_round_trip_including_half_turns(seed):
    rng = rng_from(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    for angle in (0.0, 0.3, 2.0, np.pi - 1e-7, np.pi):
        R = rotvec_to_matrix(axis * angle)
        q = rotation_to_quaternion(R)
        assert q[0] >= 0 and abs(np.linalg.norm(q) - 1) < 1e-12
        np.testing.assert_allclose(quaternion_to_rotation(q), R, atol=1e-12)


# ----------------------------------------------------------------------------- result access
def test_result_cameras_keeps_ok_cameras_only():
    cams = _cameras([0.0, 0.003])
    out = result_cameras(_result(cams))
    assert list(out) == ["cam 00", "cam 01"]
    P = _world_points(cams[1])
    np.testing.assert_allclose(out["cam 01"].project(P), cams[1].project(P), atol=1e-9)


def test_result_cameras_names_the_bad_field():
    res = _result(_cameras([0.0]))
    del res["cameras"][0]["f_mm"]
    with pytest.raises(InputError, match=r"cameras\[0\]\.f_mm"):
        result_cameras(res)
    with pytest.raises(InputError, match="domino-result/1"):
        result_cameras({"format": "domino-survey/1", "cameras": []})


# ----------------------------------------------------------------------------- OpenCV YAML
def test_opencv_yaml_exact_round_trip_and_cv2_projection(tmp_path):
    cams = _cameras([0.0, 0.0])
    path = export_opencv_yaml(_result(cams), tmp_path / "cams.yaml")
    assert sorted(os.listdir(tmp_path)) == ["cams.yaml"]  # atomic: no temporary file left
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    node = fs.getNode("cameras")
    assert node.size() == 2
    for i, cam in enumerate(cams):
        n = node.at(i)
        assert n.getNode("name").string() == f"cam {i:02d}"
        K, dist, R, t = (n.getNode(k).mat() for k in ("K", "dist", "R", "t"))
        np.testing.assert_array_equal(K, cam.K_px)  # same pixel convention as OpenCV
        P = _world_points(cam)
        uv = _cv_project(P, K, dist, R, t)
        assert np.abs(uv - cam.project(P)).max() < EXACT_PX
        assert [int(n.getNode("image_size").at(k).real()) for k in range(2)] == list(IMG)
    assert fs.getNode("failed_cameras").at(0).getNode("name").string() == "broken"
    fs.release()
    back = import_opencv_yaml(path)
    assert [b["name"] for b in back] == ["cam 00", "cam 01"]
    for b, cam in zip(back, cams):
        assert b["source"] == "tsai" and b["fit_max_px"] == 0.0
        P = _world_points(cam)
        assert np.abs(TsaiCamera.from_dict(b).project(P) - cam.project(P)).max() < EXACT_PX


def test_opencv_yaml_distorted_camera_within_best_fit(tmp_path, pipeline_result):
    path = export_opencv_yaml(pipeline_result, tmp_path / "cams.yaml")
    cams = result_cameras(pipeline_result)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    for i, cam in enumerate(cams.values()):
        n = fs.getNode("cameras").at(i)
        tol = n.getNode("dist_fit_max_px").real()
        assert 0 < tol < 0.01
        P = _world_points(cam)
        uv = _cv_project(P, n.getNode("K").mat(), n.getNode("dist").mat(), n.getNode("R").mat(), n.getNode("t").mat())
        assert np.abs(uv - cam.project(P)).max() <= tol * 1.05 + 1e-9
        assert n.getNode("tsai_kappa1_per_mm2").real() == cam.kappa1_per_mm2
    fs.release()
    for b in import_opencv_yaml(path):  # the Tsai nodes restore it exactly
        cam = cams[b["name"]]
        P = _world_points(cam)
        assert np.abs(TsaiCamera.from_dict(b).project(P) - cam.project(P)).max() < EXACT_PX


def test_opencv_yaml_without_tsai_nodes_is_converted(tmp_path, pipeline_result):
    path = export_opencv_yaml(pipeline_result, tmp_path / "cams.yaml")
    text = "\n".join(line for line in path.read_text().splitlines() if "tsai_" not in line)
    foreign = tmp_path / "foreign.yaml"
    foreign.write_text(text)
    cams = result_cameras(pipeline_result)
    for b in import_opencv_yaml(foreign, pixel_size_mm=PIX):
        assert b["source"] == "opencv" and not b["pixel_size_assumed"]
        cam, back = cams[b["name"]], TsaiCamera.from_dict(b)
        P = _world_points(cam)
        # the file holds OpenCV's best fit (<= dist_fit_max_px from Tsai); the conversion adds fit_max_px
        _, fit_max = opencv_fit_error_px(cam, b["opencv_dist"])
        assert np.abs(back.project(P) - cam.project(P)).max() <= 1.05 * (fit_max + b["fit_max_px"]) + 1e-9
        assert back.f_mm == pytest.approx(cam.f_mm, rel=1e-12)
    b = import_opencv_yaml(foreign)[0]
    assert b["pixel_size_assumed"]


def test_opencv_yaml_bad_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        import_opencv_yaml(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("%YAML:1.0\nfoo: [1, 2\n bar")
    with pytest.raises(InputError, match="OpenCV"):
        import_opencv_yaml(bad)
    bad.write_text("%YAML:1.0\nfoo: 1\n")
    with pytest.raises(InputError, match="'cameras'"):
        import_opencv_yaml(bad)
    good = export_opencv_yaml(_result(_cameras([0.0])), tmp_path / "good.yaml").read_text()
    start = good.index("      K:")
    end = good.index("      dist:")
    bad.write_text(good[:start] + good[end:])
    with pytest.raises(InputError, match=r"cameras\[0\]\.K"):
        import_opencv_yaml(bad)
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError):
        import_opencv_yaml(bad)


def test_exports_refuse_a_result_without_calibrated_cameras(tmp_path):
    res = _result([], failed=("a", "b"))
    with pytest.raises(InputError, match="no calibrated camera"):
        export_opencv_yaml(res, tmp_path / "x.yaml")
    with pytest.raises(InputError, match="no calibrated camera"):
        export_colmap_text(res, tmp_path / "colmap")
    assert not os.listdir(tmp_path)


# ----------------------------------------------------------------------------- COLMAP
def test_colmap_pixel_convention_and_pose(tmp_path):
    cams = _cameras([0.0, 0.0])
    paths = export_colmap_text(_result(cams), tmp_path)
    assert sorted(p.name for p in paths.values()) == ["cameras.txt", "images.txt", "points3D.txt"]
    colmap_cams, imgs = _read_colmap(tmp_path)
    assert len(imgs) == 2
    for (iid, q, t, cid, name, points_line), cam in zip(imgs, cams):
        model, w, h, params = colmap_cams[cid]
        assert (model, w, h) == ("OPENCV", *IMG)
        fx, fy, cx, cy = params[:4]
        assert cx == 322.25 + 0.5 and cy == 236.75 + 0.5 and COLMAP_PIXEL_OFFSET_PX == 0.5
        assert fx == pytest.approx(cam.fx_px, rel=1e-15) and fy == pytest.approx(cam.fy_px, rel=1e-15)
        assert name == f"cam_{iid - 1:02d}" and points_line == ""
        P = _world_points(cam)
        uv_colmap = _colmap_project(P, params, q, t)
        assert np.abs(uv_colmap - 0.5 - cam.project(P)).max() < EXACT_PX
    assert open(paths["points3D"]).read().count("\n") == 3  # header only: no points


def test_colmap_round_trip_exact_with_notes_and_within_fit_without(tmp_path, pipeline_result):
    export_colmap_text(pipeline_result, tmp_path / "m")
    cams = result_cameras(pipeline_result)
    back = import_colmap_text(tmp_path / "m")
    assert [b["name"] for b in back] == list(cams)
    for b in back:
        cam = cams[b["name"]]
        P = _world_points(cam)
        assert b["source"] == "tsai"
        assert np.abs(TsaiCamera.from_dict(b).project(P) - cam.project(P)).max() < EXACT_PX
    # the same model as COLMAP itself re-saves it: the '# domino-tsai' notes are gone
    lines = (tmp_path / "m" / "cameras.txt").read_text().splitlines()
    (tmp_path / "m" / "cameras.txt").write_text("\n".join(x for x in lines if not x.startswith("#")) + "\n")
    colmap_cams, imgs = _read_colmap(tmp_path / "m")
    for b, (_, q, t, cid, _, _) in zip(import_colmap_text(tmp_path / "m", pixel_size_mm=PIX), imgs):
        cam = cams[b["name"]]
        P = _world_points(cam)
        params = colmap_cams[cid][3]
        fit = np.abs(_colmap_project(P, params, q, t) - 0.5 - cam.project(P)).max()  # the file's own error
        assert 0 < fit < 0.05
        assert b["source"] == "opencv"
        err = np.abs(TsaiCamera.from_dict(b).project(P) - cam.project(P)).max()
        assert err <= 1.05 * (fit + b["fit_max_px"]) + 1e-9


def test_colmap_models_and_names(tmp_path):
    cams = _cameras([0.0, 0.003])
    res = _result(cams)
    with pytest.raises(InputError, match="PINHOLE"):
        export_colmap_text(res, tmp_path / "p", model="PINHOLE")
    export_colmap_text(_result(cams[:1]), tmp_path / "p", model="PINHOLE")
    assert _read_colmap(tmp_path / "p")[0][1][0] == "PINHOLE"
    export_colmap_text(res, tmp_path / "f", model="FULL_OPENCV")
    b = import_colmap_text(tmp_path / "f")
    assert [x["name"] for x in b] == ["cam 00", "cam 01"]  # names with spaces restored from the notes
    with pytest.raises(InputError, match="model"):
        export_colmap_text(res, tmp_path / "x", model="FISHEYE")
    res["cameras"][1]["name"] = "cam_00"
    with pytest.raises(InputError, match="same COLMAP image name"):
        export_colmap_text(res, tmp_path / "y")


def test_colmap_bad_files(tmp_path):
    with pytest.raises(InputError, match="not a folder"):
        import_colmap_text(tmp_path / "nope")
    export_colmap_text(_result(_cameras([0.0])), tmp_path)
    good = (tmp_path / "cameras.txt").read_text()
    (tmp_path / "cameras.txt").write_text(good.replace("OPENCV", "THIN_PRISM_FISHEYE"))
    with pytest.raises(InputError, match="not supported"):
        import_colmap_text(tmp_path)
    data = [x for x in good.splitlines() if x and not x.startswith("#")][0]
    (tmp_path / "cameras.txt").write_text(good.replace(data, data.rsplit(" ", 1)[0]))
    with pytest.raises(InputError, match="has 8 parameters"):
        import_colmap_text(tmp_path)
    (tmp_path / "cameras.txt").write_text(good.replace(data, "7" + data[1:]))
    with pytest.raises(InputError, match="CAMERA_ID 1 is not in cameras.txt"):
        import_colmap_text(tmp_path)
    (tmp_path / "cameras.txt").write_text(good)
    (tmp_path / "images.txt").unlink()
    with pytest.raises(InputError, match="images.txt"):
        import_colmap_text(tmp_path)


def test_imported_result_is_a_valid_result(tmp_path):
    cams = _cameras([0.002])
    export_colmap_text(_result(cams), tmp_path)
    res = imported_result(import_colmap_text(tmp_path))
    assert res["format"] == "domino-result/1" and res["summary"]["cameras_ok"] == 1
    back = result_cameras(res)["cam 00"]
    np.testing.assert_allclose(back.position_m, cams[0].position_m, atol=1e-12)
    assert json.loads(json.dumps(res))["cameras"][0]["blender_matrix_world"][3] == [0.0, 0.0, 0.0, 1.0]


def test_opencv_yaml_from_another_tool_with_rvec_and_four_coefficients(tmp_path):
    """A file in the same layout written by other code: rvec instead of R, 4 coefficients, no Tsai nodes."""
    cam = _cameras([0.003])[0]
    dist4 = opencv_radial_fit(cam, 2)[:4]
    fs = cv2.FileStorage(str(tmp_path / "other.yml"), cv2.FILE_STORAGE_WRITE)
    fs.startWriteStruct("cameras", cv2.FileNode_SEQ)
    fs.startWriteStruct("", cv2.FileNode_MAP)
    fs.write("name", "left")
    fs.startWriteStruct("image_size", cv2.FileNode_SEQ | cv2.FileNode_FLOW)
    fs.write("", IMG[0])
    fs.write("", IMG[1])
    fs.endWriteStruct()
    fs.write("K", cam.K_px)
    fs.write("dist", dist4.reshape(1, 4))
    fs.write("rvec", cv2.Rodrigues(np.array(cam.R_cam_world))[0])
    fs.write("t", np.array(cam.t_cam_world_m).reshape(3, 1))
    fs.endWriteStruct()
    fs.endWriteStruct()
    fs.release()
    (b,) = import_opencv_yaml(tmp_path / "other.yml")
    assert b["name"] == "left" and b["source"] == "opencv" and b["pixel_size_assumed"]
    P = _world_points(cam)
    ref = _cv_project(P, cam.K_px, dist4, cam.R_cam_world, cam.t_cam_world_m)  # what the file means
    assert np.abs(TsaiCamera.from_dict(b).project(P) - ref).max() <= 1.05 * b["fit_max_px"] + 1e-9
    assert b["fit_max_px"] < 0.05


def test_second_radial_term_goes_to_opencv_k2_and_comes_back(tmp_path):
    """lens model kappa1_kappa2: OpenCV's k2 (the best fit of the two-term model, within the file's
    own stated dist_fit_max_px), the Tsai nodes / COLMAP notes restore kappa2 exactly."""
    cams = [c.replace(kappa1_per_mm2=-0.004, kappa2_per_mm4=2e-4) for c in _cameras([0.0, 0.0])]
    res = _result(cams, failed=())
    path = export_opencv_yaml(res, tmp_path / "cams.yaml")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    for i, cam in enumerate(cams):
        n = fs.getNode("cameras").at(i)
        dist = n.getNode("dist").mat().ravel()
        assert dist[1] != 0.0 and np.allclose(dist, cam.to_opencv()[1])
        tol = n.getNode("dist_fit_max_px").real()
        P = _world_points(cam)
        uv = _cv_project(P, n.getNode("K").mat(), dist, n.getNode("R").mat(), n.getNode("t").mat())
        assert np.abs(uv - cam.project(P)).max() <= tol * 1.05 + 1e-9 and tol < 0.5
        assert n.getNode("tsai_kappa2_per_mm4").real() == cam.kappa2_per_mm4
    fs.release()
    for b, cam in zip(import_opencv_yaml(path), cams):
        assert TsaiCamera.from_dict(b).kappa2_per_mm4 == cam.kappa2_per_mm4
    export_colmap_text(res, tmp_path / "m")
    for b, cam in zip(import_colmap_text(tmp_path / "m"), cams):
        P = _world_points(cam)
        assert np.abs(TsaiCamera.from_dict(b).project(P) - cam.project(P)).max() < EXACT_PX
    # a camera with kappa2 only is distorted too: the radial fit is not zero
    only_k2 = cams[0].replace(kappa1_per_mm2=0.0)
    assert opencv_radial_fit(only_k2, 2)[1] != 0.0
