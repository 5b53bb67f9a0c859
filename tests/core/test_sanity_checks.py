"""No silently wrong camera, and one camera never loses the run (core.pipeline, core.calib.joint):
survey values the photos contradict are named, absurd dots dropped and named, impossible cameras
refused, the joint answer checked against the photos solved alone."""

import copy
import json
from types import SimpleNamespace

import numpy as np
import pytest

from domino_grid.core.calib import joint
from domino_grid.core.io.survey import parse_survey
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey
from domino_grid.core.sim.demo import write_photo_survey


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    r = write_photo_survey(d, 4)
    return {
        "points": json.loads(open(r["survey_points"]).read()),
        "truth": {n: c.position_m for n, c in r["truth"].cameras.items()},
        "dir": d,
    }


def _run(d: dict, **opts):
    return calibrate_survey(parse_survey(d, check_files=False), PipelineOptions(**opts))


def _cams(run_):
    return {c["name"]: c for c in run_.result["cameras"]}


def _worst_m(run_, truth):
    return max(
        np.linalg.norm(np.array(c["position_m"]) - truth[n]) for n, c in _cams(run_).items() if c["status"] == "ok"
    )


def test_clean_survey_has_no_warnings(small):
    run_ = _run(small["points"])
    assert run_.result["summary"]["solver"] == "joint" and run_.result["summary"]["warnings"] == []
    assert _worst_m(run_, small["truth"]) < 0.2


@pytest.mark.parametrize("factor", [10.0, 3.0, 0.5])
def test_contradicted_focal_length_is_named_and_not_used(small, factor):
    d = copy.deepcopy(small["points"])
    for c in d["cameras"]:
        c["focal_length_mm"] *= factor
    run_ = _run(d)
    warns = run_.result["summary"]["warnings"]
    assert len(warns) >= len(d["cameras"]) - 1 and all("focal_length_mm" in w or "position_hint_m" in w for w in warns)
    if factor == 10.0:
        assert sum("35 mm-equivalent" in w for w in warns) >= len(d["cameras"]) - 1
    assert run_.result["summary"]["solver"] == "joint"
    assert _worst_m(run_, small["truth"]) < 0.2  # as right as with the right lens value


def test_a_plausible_focal_length_is_not_flagged(small):
    d = copy.deepcopy(small["points"])
    for c in d["cameras"]:
        c["focal_length_mm"] *= 1.05  # within 20 %: a nominal lens value
    assert _run(d).result["summary"]["warnings"] == []


def test_absurd_dot_is_dropped_and_named(small):
    d = copy.deepcopy(small["points"])
    d["cameras"][1]["points_px"][4] = [1e6, -1e6]
    run_ = _run(d)
    c = _cams(run_)[d["cameras"][1]["name"]]
    assert c["status"] == "ok" and c["dropped_dots"][0]["index"] == 4
    assert any("1e+06" in w and "dropped" in w for w in c["warnings"])
    assert _worst_m(run_, small["truth"]) < 0.2


def test_all_dots_outside_the_frame_fail_the_camera_only(small):
    d = copy.deepcopy(small["points"])
    d["cameras"][0]["points_px"] = [[u + 1000, v + 1000] for u, v in d["cameras"][0]["points_px"]]
    for kw in ({}, {"joint": False}):
        cams = _cams(_run(d, **kw))
        bad = cams[d["cameras"][0]["name"]]
        assert bad["status"] == "failed" and "outside the 640x480 image" in bad["error"]
        assert all(c["status"] == "ok" for n, c in cams.items() if n != d["cameras"][0]["name"])


def test_all_null_points_fail_the_camera_only(small):
    d = copy.deepcopy(small["points"])
    d["cameras"][2]["points_px"] = [None] * len(d["cameras"][2]["points_px"])
    cams = _cams(_run(d))
    assert cams[d["cameras"][2]["name"]]["status"] == "failed"
    assert "only 0 of" in cams[d["cameras"][2]["name"]]["error"]
    assert sum(c["status"] == "ok" for c in cams.values()) == 3


def test_fitted_principal_point_outside_the_image_fails_the_camera(small):
    d = copy.deepcopy(small["points"])
    c = d["cameras"][0]
    uv = np.array(c["points_px"], dtype=float)
    c["points_px"] = ((uv - uv.mean(0)) * 0.15 + [5.0, 5.0]).tolist()  # a tiny grid in the image corner
    c["fit_principal_point"] = True
    bad = _cams(_run(d, joint=False))[c["name"]]
    assert bad["status"] == "failed"


def test_camera_far_from_its_hint_is_named(small):
    d = copy.deepcopy(small["points"])
    c = d["cameras"][0]
    c["points_px"] = c["points_px"][::-1]  # the grid read turned 180 degrees
    run_ = _run(d, joint=False)
    w = [x for x in run_.result["summary"]["warnings"] if x.startswith(c["name"])]
    assert w and "from its position_hint_m" in w[0] and "180 degrees" in w[0]
    d2 = copy.deepcopy(small["points"])
    # 0.8 m off: within the default 1 m tolerance, beyond 0.1 m plus the slack of 3 stated std of the
    # joint solve's camera position (0.1-0.4 m for the cameras of this 4-camera survey)
    d2["cameras"][0]["position_hint_m"] = (np.array(c["position_hint_m"]) + [0.8, 0, 0]).tolist()
    assert not [x for x in _run(d2).result["summary"]["warnings"] if "position_hint_m" in x]
    d2["cameras"][0]["position_hint_tolerance_m"] = 0.1
    assert [x for x in _run(d2).result["summary"]["warnings"] if "position_hint_m" in x]


def test_unexpected_exception_fails_one_camera(small, monkeypatch):
    from domino_grid.core import pipeline

    real = pipeline.calibrate_coplanar
    name = small["points"]["cameras"][1]["name"]

    def boom(world, px, **kw):
        if len(px) and np.allclose(px[0], np.array(small["points"]["cameras"][1]["points_px"][0]), atol=1e-9):
            raise ValueError("f_mm must be positive")
        return real(world, px, **kw)

    monkeypatch.setattr(pipeline, "calibrate_coplanar", boom)
    cams = _cams(_run(small["points"]))
    assert cams[name]["status"] == "failed" and "ValueError: f_mm must be positive" in cams[name]["error"]
    assert sum(c["status"] == "ok" for c in cams.values()) == 3


def _fake(outcomes, rms_joint, pos_shift=0.0, pp=None):
    cams = [o.camera for o in outcomes]
    if pos_shift:
        cams = [c.replace(t_cam_world_m=np.asarray(c.t_cam_world_m) + [pos_shift, 0, 0]) for c in cams]
    if pp is not None:
        cams[0] = cams[0].replace(principal_point_px=pp)
    return SimpleNamespace(
        photo_status=["ok"] * len(outcomes),
        rms_px=[rms_joint] * len(outcomes),
        n_points=[o.n_points for o in outcomes],
        cameras=cams,
        photo_names=[o.name for o in outcomes],
    )


def test_joint_answer_checked_against_the_photos_alone(small):
    run_ = _run(small["points"], joint=False)
    outs = list(run_.photos)
    used = list(range(len(outs)))
    own = float(np.sqrt(np.mean([o.rms_px**2 for o in outs])))
    assert joint.check_joint(outs, used, _fake(outs, own * 1.2)) is None
    msg = joint.check_joint(outs, used, _fake(outs, own * 40 + 1.0))
    assert msg and "times those of the same photos solved alone" in msg
    assert "principal point" in joint.check_joint(outs, used, _fake(outs, own, pp=(-675.0, -741.0)))
    assert "moves" in joint.check_joint(outs, used, _fake(outs, own, pos_shift=5.0))


def test_a_camera_carried_along_by_its_tiles_is_not_a_move(small):
    """A long chain's drift moves the tiles (and the cameras on them) by metres from nominal; the
    photo alone is solved on the nominal tiles: the joint answer is compared with that answer
    carried along by the tiles of its step, so a camera that moved WITH its tiles is no reason to
    reject, one that moved against them still is."""
    import dataclasses

    from domino_grid.core.target import Placement

    run_ = _run(small["points"], joint=False)
    outs = [
        dataclasses.replace(o, survey_photo=dataclasses.replace(o.survey_photo, step=k))
        for k, o in enumerate(run_.photos)
    ]
    used = list(range(len(outs)))
    own = float(np.sqrt(np.mean([o.rms_px**2 for o in outs])))
    fake = _fake(outs, own, pos_shift=5.0)
    nominal, refined = [], []
    for k, (o, c) in enumerate(zip(outs, fake.cameras)):
        d = np.asarray(c.position_m) - np.asarray(o.camera.position_m)
        assert np.linalg.norm(d) > 4.0
        p = Placement(id=f"p{k}", kind="dotted", corner_m=tuple(o.camera.position_m[:2] - 1.0), yaw_deg=0.0, steps=(k,))
        nominal.append(p)
        refined.append(dataclasses.replace(p, corner_m=tuple(np.asarray(p.corner_m) + d[:2])))
    fake.nominal_placements, fake.placements = tuple(nominal), tuple(refined)
    assert joint.check_joint(outs, used, fake) is None  # moved with its tiles
    fake.placements = tuple(nominal)  # the tiles stayed: the cameras moved alone
    assert "moves" in joint.check_joint(outs, used, fake)


def test_a_weak_view_whose_fitted_principal_point_runs_off_is_solved_with_it_held(small):
    """The sample site's cam01 seeing a small distant 4 x 4 grid (1 % of the image; predicted std of
    f 2 % of f with the principal point held): with it fitted, Tsai runs off to f -> 0 for about a
    third of the noise draws (seed 0 is one) and refuses the view; the pipeline then solves it with
    the principal point held and says so."""
    from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar
    from domino_grid.core.errors import DegenerateViewError
    from domino_grid.core.sim.demo import demo_site
    from domino_grid.core.target import GridSpec

    true = demo_site(2).camera("cam01").to_camera().replace(kappa1_per_mm2=0.0058, principal_point_px=(322.9, 234.2))
    P = GridSpec(4, 4, (2.295, 9.741), (0.0, 0.382), (0.51, 0.0)).points_world_m()
    uv = true.project(P) + np.random.default_rng(0).normal(0.0, 0.1, (len(P), 2))
    kw = dict(image_size_wh=true.image_size_wh, pixel_size_mm=true.pixel_size_mm)
    with pytest.raises(DegenerateViewError, match="not separable"):
        calibrate_coplanar(P, uv, **kw, options=TsaiOptions(focal_length_mm=3.5, fit_principal_point=True))
    d = copy.deepcopy(small["points"])
    c = {
        "name": "weak",
        "image_size_px": list(true.image_size_wh),
        "pixel_size_mm": list(true.pixel_size_mm),
        "focal_length_mm": 3.5,
        "principal_point_px": [319.5, 239.5],
        "fit_principal_point": True,
        "points_world_m": P.tolist(),
        "points_px": uv.tolist(),
    }
    d["cameras"] = d["cameras"][:1] + [c]
    weak = _cams(_run(d, joint=False))["weak"]
    assert weak["status"] == "ok"
    assert any("does not determine the principal point" in w for w in weak["warnings"])
    assert np.linalg.norm(np.array(weak["position_m"]) - true.position_m) < 5 * np.linalg.norm(
        weak["std"]["position_m"]
    )
    assert abs(weak["f_mm"] - true.f_mm) < 5 * weak["std"]["f_mm"]
