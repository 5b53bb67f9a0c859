"""`domino plan`: outputs, exit codes, and one clear message for every kind of bad site file."""

import copy
import json
import os

import numpy as np
import pytest

from domino_grid.cli import main
from domino_grid.core.errors import InputError
from domino_grid.core.plan.site import load_site, save_site, site_from_dict, site_to_dict
from domino_grid.core.sim.sample_site import sample_site, write_sample_site


@pytest.fixture(scope="module")
def sample_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("site")
    return write_sample_site(d)


def _write(tmp_path, d, name="site.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d) if not isinstance(d, str) else d)
    return str(p)


def test_plan_writes_plan_survey_sheets_and_maps(sample_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", sample_dir, "--out", str(out)]) == 0
    plan = json.loads((out / "plan.json").read_text())
    survey = json.loads((out / "survey.json").read_text())
    assert plan["format"] == "domino-plan/1" and survey["format"] == "domino-survey/1"
    assert plan["unplanned"] == [] and plan["moves_total"] == sum(len(s["moves"]) for s in plan["steps"])
    photos_main = [c for c in survey["cameras"] if c.get("camera_id", c["name"]) == c["name"]]
    assert len(photos_main) == 12
    for c in survey["cameras"]:
        assert {"name", "step", "grid", "position_hint_m", "image_size_px", "pixel_size_mm", "focal_length_mm"} <= set(
            c
        ) and "image" not in c
    for p in survey["placements"]:
        assert {"id", "kind", "corner_m", "yaw_deg", "steps", "adjoins", "surveyed", "sigma_m"} <= set(p)
    sheets = sorted(os.listdir(out / "crew_sheets"))
    assert len(sheets) == len(plan["steps"])
    assert (out / "coverage_density.png").stat().st_size > 1000 and (out / "coverage_overlap.png").exists()
    assert "planned 12/12 cameras" in capsys.readouterr().out
    assert not [f for f in os.listdir(out) if f.startswith(".tmp")]


def test_plan_exits_1_and_explains_an_unplannable_camera(sample_dir, tmp_path, capsys):
    d = json.loads(open(sample_dir).read())
    d["cameras"].append(
        {
            "name": "skycam",
            "position_m": [2.0, 5.0, 2.7],
            "look_at_m": [4.0, 5.0, 5.0],
            "image_size_px": [640, 480],
            "pixel_size_mm": [0.0074, 0.0074],
            "focal_length_mm": 6.0,
        }
    )
    d.pop("floorplan")
    site = _write(tmp_path, d)
    out = tmp_path / "out"
    assert main(["plan", site, "--out", str(out), "--no-crew-sheets", "--no-coverage"]) == 1
    plan = json.loads((out / "plan.json").read_text())
    assert [u["name"] for u in plan["unplanned"]] == ["skycam"] and "floor" in plan["unplanned"][0]["reason"]
    survey = json.loads((out / "survey.json").read_text())
    assert "skycam" not in {c.get("camera_id", c["name"]) for c in survey["cameras"]}
    assert len({c.get("camera_id", c["name"]) for c in survey["cameras"]}) == 12
    assert "skycam not planned" in capsys.readouterr().err


def _valid_dict():
    d = site_to_dict(sample_site(with_floorplan=False))
    return json.loads(json.dumps(d))


def _set(d, path, value):
    keys = path.replace("]", "").replace("[", ".").split(".")
    node = d
    for k in keys[:-1]:
        node = node[int(k)] if k.isdigit() else node[k]
    last = keys[-1]
    if value is _DELETE:
        del node[int(last) if last.isdigit() else last]
    else:
        node[int(last) if last.isdigit() else last] = value


_DELETE = object()
BAD = [
    ("format", "domino-site/0", "format"),
    ("floor_m", [[0, 0], [1, 1]], "floor_m"),
    ("floor_m", [[0, 0], [1, 1], [1, 0], [0, 1]], "floor_m"),
    ("floor_m.2", [1.0, "x"], "floor_m[2][1]"),
    ("walls_m.3", [[1, 1], [1, 1]], "walls_m[3]"),
    ("wall_height_m", -1, "wall_height_m"),
    ("cameras.3.position_m", [1, 2], "cameras[3].position_m"),
    ("cameras.3.position_m", [1, 2, -0.5], "cameras[3].position_m"),
    ("cameras.1.look_at_m", _DELETE, "cameras[1].look_at_m"),
    ("cameras.2.name", "cam00", "cameras[2].name"),
    ("cameras.0.image_size_px", [640.5, 480], "cameras[0].image_size_px[0]"),
    ("cameras.0.pixel_size_mm", [7.4, 7.4], "cameras[0].pixel_size_mm"),
    ("cameras.5.focal_length_mm", 0, "cameras[5].focal_length_mm"),
    ("cameras.5.zoom", 2, "cameras[5].zoom"),
    ("cameras", [], "cameras"),
    ("inventory.dotted", 0, "inventory.dotted"),
    ("inventory.triangle", 2, "inventory.triangle"),
    ("target.dot_size_m", 0.5, "target.dot_size_m"),
    ("lattice", {"origin_m": [0, 0, 0]}, "lattice.origin_m"),
]


@pytest.mark.parametrize("path,value,field", BAD, ids=[b[2] + ":" + str(b[1])[:12] for b in BAD])
def test_bad_site_fields_give_one_message_naming_the_field(tmp_path, capsys, path, value, field):
    d = _valid_dict()
    _set(d, path, value)
    site = _write(tmp_path, d)
    with pytest.raises(InputError) as exc:
        load_site(site)
    assert exc.value.field == field and site in str(exc.value)
    assert main(["plan", site, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"field '{field}'" in err and site in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_unreadable_or_invalid_json_exits_2(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "missing.json"), "--out", str(tmp_path / "o")]) == 2
    assert "missing.json" in capsys.readouterr().err
    bad = _write(tmp_path, '{"format": "domino-site/1", "floor_m": [[0, 0],, ]}')
    assert main(["plan", bad, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "not valid JSON" in err and "line 1" in err
    assert main(["plan", "--out", str(tmp_path / "o")]) == 2  # missing SITE.json
    assert main(["plan", bad, "--out", str(tmp_path / "o"), "--min-quality", "3"]) == 2


def test_site_round_trips_through_json(tmp_path):
    site = sample_site()
    p = save_site(site, tmp_path / "s.json")
    back = load_site(p)
    assert site_to_dict(back) == site_to_dict(site)
    assert np.array_equal(back.walls_m, site.walls_m) and back.inventory == site.inventory
    c0, b0 = site.cameras[0].to_camera(), back.cameras[0].to_camera()
    assert np.allclose(c0.R_cam_world, b0.R_cam_world) and np.allclose(c0.position_m, site.cameras[0].position_m)
    assert back.floorplan.pixels_per_m == site.floorplan.pixels_per_m
    # defaults: no walls, default wall height and target, 8 dotted tiles
    d = {
        "format": "domino-site/1",
        "floor_m": [[0, 0], [4, 0], [4, 4], [0, 4]],
        "cameras": [copy.deepcopy(site_to_dict(site)["cameras"][0])],
    }
    s2 = site_from_dict(d)
    assert s2.walls_m.shape == (0, 2, 2) and s2.wall_height_m == 2.5 and s2.inventory.dotted == 8


def test_a_round_dot_target_and_a_lens_go_from_the_site_to_the_survey(tmp_path, capsys):
    """A site's ``target.dot_shape`` is read (as in the survey; it was refused as an unknown field)
    and kept through the site file and into the survey skeleton, with each camera's kappa1 (the
    solve's start and `predict`'s lens). A camera whose pincushion lens folds inside the image is
    planned or refused with a reason, never a traceback (its footprint was NaN). A floorplan image
    that is not there is said in a warning (it was ignored without a word)."""
    site = sample_site()
    d = site_to_dict(site)
    d["floorplan"] = {"image": "no_such_plan.png", "pixels_per_m": 50.0, "origin_px": [0, 0]}
    d["target"]["dot_shape"] = "round"
    d["cameras"][0]["kappa1_per_mm2"] = -0.01
    d["cameras"][1]["kappa1_per_mm2"] = -0.2  # fold at 1.3 mm, inside the 640 x 480 image (2.96 mm)
    back = site_from_dict(d)
    assert back.target.dot_shape == "round" and site_to_dict(back)["target"]["dot_shape"] == "round"
    assert "dot_shape" not in site_to_dict(site)["target"]  # square, the default: not written
    out = tmp_path / "out"
    rc = main(["plan", _write(tmp_path, d), "--out", str(out), "--no-coverage"])
    assert rc in (0, 1)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "floorplan.image" in err and "no_such_plan.png not found" in err
    survey = json.loads((out / "survey.json").read_text())
    assert survey["target"]["dot_shape"] == "round"
    by = {c["name"]: c for c in survey["cameras"]}
    first = d["cameras"][0]["name"]
    assert by[first]["kappa1_per_mm2"] == -0.01
    assert all(
        "kappa1_per_mm2" not in c for n, c in by.items() if n.split(".")[0] not in (first, d["cameras"][1]["name"])
    )
    plan = json.loads((out / "plan.json").read_text())
    assert d["cameras"][1]["name"] in by or d["cameras"][1]["name"] in {u["name"] for u in plan["unplanned"]}


def test_plan_writes_the_predicted_world_error_and_extra_photos_unless_asked_not_to(tmp_path, capsys):
    from domino_grid.core.sim.planning_sites import room_site

    site = save_site(room_site(1), tmp_path / "room.json")  # (a room whose plan gains from extra photos)
    out, out1 = tmp_path / "o", tmp_path / "o1"
    assert main(["plan", site, "--out", str(out), "--no-crew-sheets", "--no-coverage"]) == 0
    said = capsys.readouterr().out
    survey = json.loads((out / "survey.json").read_text())
    plan = json.loads((out / "plan.json").read_text())
    assert (
        survey["predicted_world_error_mm"] > 0
        and plan["predicted_world_error_mm"] == survey["predicted_world_error_mm"]
    )
    assert f"predicted world error {survey['predicted_world_error_mm']:.1f} mm" in said
    extra = [c for c in survey["cameras"] if c.get("camera_id", c["name"]) != c["name"]]
    assert extra and "extra photos" in said
    possible = said.split("extra photos possible")[1].splitlines()[0]
    assert all(c["name"] in possible for c in extra)  # every planned one is among the possible ones
    for c in extra:
        cam, step = c["name"].rsplit(".s", 1)
        assert c["camera_id"] == cam and c["fixed_pose"] is True and c["step"] == int(step) and len(step) == 2
        assert cam in plan["steps"][c["step"]]["cameras"]
    assert main(["plan", site, "--out", str(out1), "--no-crew-sheets", "--no-coverage", "--no-extra-photos"]) == 0
    survey1 = json.loads((out1 / "survey.json").read_text())
    assert [c["name"] for c in survey1["cameras"]] == [c["name"] for c in survey["cameras"] if c not in extra]
    assert all("camera_id" not in c and "fixed_pose" not in c for c in survey1["cameras"])


@pytest.mark.parametrize(
    "args,field",
    [
        (["--resolution", "inf"], "--resolution"),
        (["--resolution", "nan"], "--resolution"),
        (["--resolution", "-1"], "--resolution"),
        (["--share-quality", "0"], "--share-quality"),
        (["--aim-tolerance-deg", "20"], "--aim-tolerance-deg"),
        (["--aim-tolerance-deg", "nan"], "--aim-tolerance-deg"),
        (["--strategy", "magic"], None),
        (["--all-extra-photos", "--no-extra-photos"], "--all-extra-photos"),
        (["--close-loop", "--no-extra-photos"], "--close-loop"),
    ],
)
def test_bad_plan_options_are_exit_2_with_one_line(sample_dir, tmp_path, capsys, args, field):
    assert main(["plan", sample_dir, "--out", str(tmp_path / "o"), *args]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and not (tmp_path / "o").exists()
    if field:
        assert err.count("\n") == 1 and f"field '{field}'" in err


def test_a_coverage_that_cannot_fit_says_so_before_planning(tmp_path, capsys):
    from domino_grid.core.sim.planning_sites import large_floor_site

    site = save_site(large_floor_site(50, size_m=1000.0), tmp_path / "km.json")
    assert main(["plan", site, "--out", str(tmp_path / "o"), "--resolution", "0.05"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs about" in err and "GB: use --resolution 0.2" in err
    assert not (tmp_path / "o").exists()
