"""The README's Quickstart walked as its buttons do: Import Site, Plan Leapfrog with 6 survey tiles,
Assign Photos (the demo's truth photographed by the numpy renderer), the surveyed tiles moved to their
measured poses, Calibrate All Cameras; the cameras equal `calibrate` on the survey the panel wrote.
Then the partial failures, Calibrate Selected Cameras and a re-shoot, on the same planned scene."""

import importlib
import json
import shutil
import types

import bpy
import numpy as np
import pytest
from _ui import draw_panels, op, view3d

SEED = 2001


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _plan_and_shoot(addon, root, *, survey_tiles: int, extra_photos: bool, close_loop: bool = False):
    """The sample site imported and planned in a saved .blend, and one photo per planned photo entry of
    the truth as the crew laid and mounted it (numpy renderer: fast, the same as bench/): a fixed
    camera's further photos (<camera>.sNN) are taken by its one mounting."""
    cv2 = importlib.import_module("cv2")
    site_path = _mod(addon, "core.sim.sample_site").write_sample_site(root / "site")
    bpy.ops.wm.read_homefile(use_empty=True)
    blend = root / "site.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))  # saved: the Output Folder //domino_out/ is next to it
    assert op("import_site", filepath=str(site_path)) == {"FINISHED"}
    bpy.context.scene.domino.survey_tiles = survey_tiles
    assert op("plan_leapfrog", extra_photos=extra_photos, close_loop=close_loop) == {"FINISHED"}
    skeleton = json.loads((root / "domino_out" / "survey.json").read_text())
    plan = _mod(addon, "bridge.scene_site").stored_plan()
    site = _mod(addon, "core.plan.site").load_site(site_path)
    survey0 = _mod(addon, "core.io.survey").parse_survey(skeleton, check_files=False, require_photos=False)
    # a fixed camera's further photos (<camera>.sNN) are of the camera named by their camera_id
    cams = {c.name: site.camera(c.camera_id or c.name).to_camera() for c in survey0.photos}
    truth = _mod(addon, "core.sim.demo").demo_truth(survey0, cams, SEED)
    true_by_id = {p.id: p for p in truth.placements}
    render = _mod(addon, "core.sim.synthetic").render_step_photo
    photos = root / "photos"
    photos.mkdir()
    for k, st in enumerate(plan["steps"]):
        on_floor = [true_by_id[pid] for pid in st["placements"]]
        names = [p["photo"] for p in st["photos"]] if "photos" in st else st["cameras"]
        for i, name in enumerate(names):
            img = render(
                truth.cameras[name], on_floor, site.target, rng=np.random.default_rng([SEED, k, i]), floor_seed=SEED
            )
            cv2.imwrite(str(photos / f"{name}.png"), img)
    bpy.ops.wm.save_mainfile()
    return types.SimpleNamespace(
        root=root, blend=blend, photos=photos, truth=truth, skeleton=skeleton, plan=plan, site=site, on_floor=true_by_id
    )


@pytest.fixture(scope="module")
def planned(addon, tmp_path_factory):
    """The Quickstart's plan (6 survey tiles) with one photo per camera (Extra Photos off, as the demo plans)."""
    return _plan_and_shoot(addon, tmp_path_factory.mktemp("quickstart"), survey_tiles=6, extra_photos=False)


def test_extra_photos_of_fixed_cameras_through_the_panel(addon, tmp_path_factory, tmp_path, capsys):
    """Plan Leapfrog's default plans further photos of fixed cameras where they help: they become photo
    entries of their camera, Assign Photos fills them by name, and Calibrate solves every photo, the same
    as `calibrate` on the survey the panel wrote."""
    shot = _plan_and_shoot(addon, tmp_path_factory.mktemp("extra"), survey_tiles=0, extra_photos=True)
    extra = [c for c in shot.skeleton["cameras"] if c["name"] != c.get("camera_id", c["name"])]
    assert extra, "the sample site's default plan has further photos of fixed cameras"
    assert all(c["fixed_pose"] and c["name"].startswith(c["camera_id"] + ".s") for c in extra)
    _open(shot, tmp_path)
    n = len(shot.skeleton["cameras"])
    out = capsys.readouterr().out
    assert f"{n} of {n} photo entries got a photo from photos/" in out, out
    for c in extra:  # the further photo is an entry of its camera, not a camera of its own
        assert c["name"] not in bpy.data.objects
        entries = [e.name for e in bpy.data.objects[c["camera_id"]].domino.photo_entries]
        assert c["name"] in entries
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    out = capsys.readouterr().out
    calib = tmp_path / "out" / "calibration"
    panel = json.loads((calib / "result.json").read_text())
    ok = {c["name"] for c in panel["cameras"] if c["status"] == "ok"}
    # a truth camera is mounted up to 2 cm / 0.3 deg off its plan: a dot near the frame may leave it
    assert f"{len(ok)} of {n} photos calibrated (joint" in out and len(ok) >= n - 1, out
    assert {c["name"] for c in extra} <= ok
    written = {c["name"]: c for c in json.loads((calib / "survey.json").read_text())["cameras"]}
    for c in extra:
        assert written[c["name"]]["camera_id"] == c["camera_id"] and written[c["name"]]["fixed_pose"] is True
        assert written[c["camera_id"]]["camera_id"] == c["camera_id"]
    cli_out = tmp_path / "cli"
    args = ["calibrate", str(calib / "survey.json"), "--out", str(cli_out), "--no-blend", "--no-report", "--quiet"]
    assert addon.cli.main(args) == (0 if len(ok) == n else 1)  # 1: a camera failed, as in the panel
    cli = {c["name"]: c for c in json.loads((cli_out / "result.json").read_text())["cameras"]}
    assert {c["name"] for c in cli.values() if c["status"] == "ok"} == ok
    for c in (c for c in panel["cameras"] if c["name"] in ok):
        np.testing.assert_allclose(_camera_params(c), _camera_params(cli[c["name"]]), rtol=1e-6, atol=1e-9)


def _open(planned, tmp_path, photos=None):
    bpy.ops.wm.open_mainfile(filepath=str(planned.blend))
    scene = bpy.context.scene
    scene.domino.output_dir = str(tmp_path / "out")
    assert op("assign_photos", directory=str(photos or planned.photos)) == {"FINISHED"}
    return scene


def _measure_survey_tiles(addon, scene, planned):
    """The crew measured the survey tiles: move each tile object to its measured pose (as a user would)."""
    ss = _mod(addon, "bridge.scene_site")
    measured = {p.id: p for p in planned.truth.surveyed_placements if p.surveyed}
    moved = 0
    for o in ss.plan_tile_objects(scene):
        p = measured.get(ss.placement_of(scene, o).id)
        if p is None:
            continue
        o.location.x, o.location.y = p.corner_m
        o.rotation_euler.z = np.radians(p.yaw_deg)
        moved += 1
    bpy.context.view_layer.update()
    assert moved == 6
    return measured


def _camera_params(entry):
    return np.concatenate(
        [
            [entry["f_mm"], entry["kappa1_per_mm2"], *entry["principal_point_px"]],
            np.ravel(entry["R_cam_world"]),
            entry["t_cam_world_m"],
        ]
    )


def test_quickstart_panel_equals_command_line(addon, planned, tmp_path, capsys):
    rs = _mod(addon, "bridge.result_scene")
    scene = _open(planned, tmp_path)
    out = capsys.readouterr().out
    assert "12 of 12 cameras got a photo from photos/" in out
    measured = _measure_survey_tiles(addon, scene, planned)
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "12 of 12 cameras calibrated (joint" in out, out
    calib = tmp_path / "out" / "calibration"
    panel = json.loads((calib / "result.json").read_text())
    assert panel["summary"]["solver"] == "joint" and panel["summary"]["cameras_ok"] == 12
    # the survey the panel wrote is the plan's survey.json, with the photos, the principal point fitted
    # (Auto: joint) and the survey tiles where the crew measured them
    written = json.loads((calib / "survey.json").read_text())
    want = {c["name"]: c for c in planned.skeleton["cameras"]}
    assert sorted(c["name"] for c in written["cameras"]) == sorted(want)
    for c in written["cameras"]:
        w = want[c["name"]]
        for key in ("step", "grid", "image_size_px", "pixel_size_mm", "focal_length_mm", "principal_point_px"):
            assert c[key] == w[key], (c["name"], key, c[key], w[key])
        np.testing.assert_allclose(c["position_hint_m"], w["position_hint_m"], atol=1e-4)
        assert c["fit_principal_point"] is True and not c["image"].startswith("/")  # relative: the folder moves
        assert (calib / c["image"]).resolve() == (planned.photos / f"{c['name']}.png").resolve()
    plan_pls = {p["id"]: p for p in planned.skeleton["placements"]}
    assert len(written["placements"]) == len(plan_pls)
    for p in written["placements"]:
        q = plan_pls[p["id"]]
        for key in ("kind", "steps", "adjoins", "surveyed", "sigma_m", "sigma_yaw_deg"):
            assert p[key] == q[key], (p["id"], key)
        if p["id"] in measured:
            np.testing.assert_allclose(p["corner_m"], measured[p["id"]].corner_m, atol=2e-6)  # float32 location
            assert abs(p["yaw_deg"] - measured[p["id"]].yaw_deg) < 1e-4
        else:  # the plan's own values (survey.json rounds them to 1e-6 m)
            np.testing.assert_allclose(p["corner_m"], q["corner_m"], atol=1e-6)
            assert abs(p["yaw_deg"] - q["yaw_deg"]) < 1e-9
    # `calibrate` on that file gives the same cameras (to 1e-6)
    cli_out = tmp_path / "cli"
    assert (
        addon.cli.main(
            ["calibrate", str(calib / "survey.json"), "--out", str(cli_out), "--no-blend", "--no-report", "--quiet"]
        )
        == 0
    )
    cli = {c["name"]: c for c in json.loads((cli_out / "result.json").read_text())["cameras"]}
    for c in panel["cameras"]:
        np.testing.assert_allclose(_camera_params(c), _camera_params(cli[c["name"]]), rtol=1e-6, atol=1e-9)
    # the calibrated Blender cameras are result.json's (the planned ones keep their names: <name>.calibrated)
    Tsai = _mod(addon, "core.geometry.camera_model").TsaiCamera
    bc = _mod(addon, "bridge.cameras")
    for c in panel["cameras"]:
        obj = rs.own_calibrated_camera(scene, c["name"])
        assert obj is not None and obj.name == f"{c['name']}.calibrated" and obj.domino.calib_solver == "joint"
        np.testing.assert_allclose(bc.read_camera(obj, scene).to_params(), Tsai.from_dict(c).to_params(), rtol=1e-12)
        assert abs(obj.domino.calib_centre_std_mm - 1000 * np.linalg.norm(c["std"]["position_m"])) < 1e-3
        assert obj.domino.calib_world_std_mm > 0
    # and they are right: each centre within 5 sigma (+ 2 mm) of the truth, the floor error a few mm
    for c in panel["cameras"]:
        err = np.asarray(c["position_m"]) - planned.truth.cameras[c["name"]].position_m
        assert np.all(np.abs(err) < 5 * np.asarray(c["std"]["position_m"]) + 0.002), (c["name"], err)
    assert panel["summary"]["world_std_rms_mm"] < 6.0
    # the panels show it: short status lines, every panel draws
    p = scene.domino
    assert p.calibration_summary in (f"{w} 12/12 calibrated (joint)" for w in ("PASS", "CHECK"))
    assert panel["summary"]["verdict"] in ("PASS", "CHECK") and (calib / "report.html").is_file()
    assert planned.skeleton["predicted_world_error_mm"] > 0  # the verdict's tolerance, as `plan` writes it
    assert len(p.plan_summary) <= 40 and "12/12 planned" in p.plan_summary
    bpy.context.view_layer.objects.active = bpy.data.objects["cam03"]
    log = draw_panels(bpy.context)
    assert ("list", "DOMINO_UL_cameras", 12) in log
    assert any(k == "label" and t.startswith("cam03.calibrated: ") and "px RMS (joint)" in t for k, t, _ in log)
    # a re-shoot: cam03's photo replaced; calibrating again re-solves in place and says what changed
    cv2 = importlib.import_module("cv2")
    st = next(k for k, s in enumerate(planned.plan["steps"]) if "cam03" in s["cameras"])
    on_floor = [planned.on_floor[pid] for pid in planned.plan["steps"][st]["placements"]]
    render = _mod(addon, "core.sim.synthetic").render_step_photo
    photos = tmp_path / "photos"
    shutil.copytree(planned.photos, photos)
    img = render(
        planned.truth.cameras["cam03"], on_floor, planned.site.target, rng=np.random.default_rng(7), floor_seed=SEED
    )
    cv2.imwrite(str(photos / "cam03.png"), img)
    assert op("assign_photos", directory=str(photos)) == {"FINISHED"}
    n_objects = len(bpy.data.objects)
    capsys.readouterr()
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "re-solved: new photo for cam03" in out and "12 of 12 cameras calibrated" in out, out
    assert len(bpy.data.objects) == n_objects


def test_surveyed_tiles_marked_and_coloured(addon, planned, tmp_path):
    """Plan Leapfrog with Survey Tiles: the recommended tiles are surveyed in survey.json and purple."""
    ss, sp = _mod(addon, "bridge.scene_site"), _mod(addon, "bridge.scene_plan")
    bpy.ops.wm.open_mainfile(filepath=str(planned.blend))
    scene = bpy.context.scene
    surveyed = {p.id for p in sp.read_tiles(scene) if p.surveyed}
    assert len(surveyed) == 6
    assert {p["id"] for p in planned.skeleton["placements"] if p["surveyed"]} == surveyed
    for o in ss.plan_tile_objects(scene):
        pid = json.loads(o[sp.PLACEMENT_KEY])["id"]
        assert np.allclose(o.color, ss.SURVEYED_RGBA) == (pid in surveyed), pid
    # the crew measured one more tile to check the result: Check Tile holds it out of the solve
    tile = next(o for o in ss.plan_tile_objects(scene) if json.loads(o[sp.PLACEMENT_KEY])["id"] not in surveyed)
    tile.domino.check_tile = True
    bpy.context.view_layer.objects.active = tile
    log = draw_panels(bpy.context, ["DOMINO_PT_tiles"])
    assert ("prop", "check_tile", None) in log
    pls = _mod(addon, "bridge.scene_survey").scene_placements(scene)
    p = next(p for p in pls if p["id"] == json.loads(tile[sp.PLACEMENT_KEY])["id"])
    assert p["surveyed"] is True and p["check_only"] is True
    survey = dict(planned.skeleton, placements=pls)
    assert _mod(addon, "core.io.survey").parse_survey(survey, check_files=False, require_photos=False)


def test_partial_failures_name_the_camera_and_keep_the_rest(addon, planned, tmp_path, capsys):
    cv2 = importlib.import_module("cv2")
    rs = _mod(addon, "bridge.result_scene")
    photos = tmp_path / "photos"
    shutil.copytree(planned.photos, photos)
    (photos / "cam05.png").write_bytes(b"not a photo")  # corrupt
    small = cv2.imread(str(photos / "cam02.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(photos / "cam02.png"), small[::2, ::2])  # wrong size
    scene = _open(planned, tmp_path, photos)
    (photos / "cam07.png").unlink()  # removed after it was assigned: photo not found
    bpy.data.objects["cam09"].domino.step = -1  # no step while the scene has planned tiles
    cv2.imwrite(str(photos / "cam04.png"), np.full((480, 640), 90, np.uint8))  # no dots in it: grid not found
    bpy.data.objects["cam11"].domino.photo_path = ""  # no photo at all
    o8 = bpy.data.objects["cam08"].domino
    o8.grid_origin_m = (o8.grid_origin_m[0] + 20.0, o8.grid_origin_m[1] + 20.0)  # a grid where no tile lies
    capsys.readouterr()
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "5 of 12 cameras calibrated (joint" in out, out
    lines = {ln.split(": ", 2)[1]: ln for ln in out.splitlines() if ln.startswith("Warning: cam")}
    assert "photo not found" in lines["cam07"] and "Assign Photos" in lines["cam07"]
    assert "photo unreadable" in lines["cam05"]
    assert "photo is 320x240 px but the camera is 640x480 px" in lines["cam02"]
    assert "Step is -1" in lines["cam09"] and "made-up grid" in lines["cam09"]
    assert "grid not found" in lines["cam04"] and "Rows and Columns" in lines["cam04"]
    assert "no Photo set" in lines["cam11"]
    assert "lies on no placement of step" in lines["cam08"] and "Step and grid (Calibrate panel)" in lines["cam08"]
    result = json.loads((tmp_path / "out" / "calibration" / "result.json").read_text())
    ok = {c["name"] for c in result["cameras"] if c["status"] == "ok"}
    assert result["summary"]["solver"] == "joint" and len(ok) == 5
    assert {c["name"] for c in result["cameras"]} == ok | {"cam04"}  # the others never reached the solve
    for name in [f"cam{i:02d}" for i in range(12)]:
        assert (rs.own_calibrated_camera(scene, name) is not None) == (name in ok), name


def test_calibrate_selected_solves_with_every_photo(addon, planned, tmp_path, capsys):
    rs = _mod(addon, "bridge.result_scene")
    scene = _open(planned, tmp_path)
    for o in bpy.context.selected_objects:
        o.select_set(False)
    for name in ("cam03", "cam05"):
        bpy.data.objects[name].select_set(True)
    capsys.readouterr()
    assert op("calibrate_cameras") == {"FINISHED"}
    assert "2 of 2 selected cameras calibrated (joint" in capsys.readouterr().out
    made = {n: rs.own_calibrated_camera(scene, n) for n in (f"cam{i:02d}" for i in range(12))}
    assert {n for n, o in made.items() if o is not None} == {"cam03", "cam05"}
    result = json.loads((tmp_path / "out" / "calibration" / "result.json").read_text())
    assert result["summary"]["cameras_ok"] == 12  # every photo tied the placements together
    # a selected camera without a photo is skipped with a note
    bpy.data.objects["cam06"].domino.photo_path = ""
    bpy.data.objects["cam06"].select_set(True)
    capsys.readouterr()
    assert op("calibrate_cameras") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "2 of 2 selected cameras calibrated" in out and "cam06: no Photo set" in out and "skipped" in out, out
    # select all (calibrated cameras, a camera of the user's without a photo): nothing fails
    user = bpy.data.objects.new("my camera", bpy.data.cameras.new("my camera"))
    scene.collection.objects.link(user)
    first = made["cam03"]
    for o in bpy.context.view_layer.objects:
        try:
            o.select_set(True)
        except RuntimeError:  # hidden tiles of other steps
            pass
    capsys.readouterr()
    assert op("calibrate_cameras") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "11 of 11 selected cameras calibrated" in out and "my camera: not a planned camera" in out, out
    assert rs.own_calibrated_camera(scene, "cam03") is first  # updated in place


def test_calibrate_survey_file_takes_the_plans_survey_and_the_scenes_photos(addon, planned, tmp_path, capsys):
    scene = _open(planned, tmp_path)
    scene.domino.survey_path = str(planned.root / "domino_out" / "survey.json")  # no "image" in it
    capsys.readouterr()
    assert op("calibrate_survey") == {"FINISHED"}
    assert "12 of 12 cameras calibrated (joint" in capsys.readouterr().out
    calib = tmp_path / "out" / "calibration"
    written = json.loads((calib / "survey.json").read_text())
    for c in written["cameras"]:
        assert (calib / c["image"]).resolve() == (planned.photos / f"{c['name']}.png").resolve()
    assert written["placements"] == planned.skeleton["placements"]  # the file's placements, as they are
    assert json.loads((planned.root / "domino_out" / "survey.json").read_text()) == planned.skeleton  # untouched


# ----------------------------------------------------------------------------- the plan's loop camera
@pytest.fixture(scope="module")
def looped(addon, tmp_path_factory):
    """The sample site planned with Close Loop (its loop camera's photos fit their principal point) and shot."""
    return _plan_and_shoot(addon, tmp_path_factory.mktemp("loop"), survey_tiles=0, extra_photos=True, close_loop=True)


def _calibrate_both_ways(addon, looped, tmp_path, mode, capsys):
    """Calibrate All Cameras with Principal Point ``mode``, then `calibrate --from-blend` on the .blend saved
    so: (panel report, panel result, CLI stderr, CLI result)."""
    scene = _open(looped, tmp_path / mode)
    scene.domino.principal_point = mode
    capsys.readouterr()
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    said = capsys.readouterr().out
    panel = json.loads((tmp_path / mode / "out" / "calibration" / "result.json").read_text())
    blend = looped.root / f"loop_{mode}.blend"  # beside the plan's: its photos are relative to it (//photos)
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    out = tmp_path / mode / "batch"
    args = ["calibrate", "--from-blend", str(blend), "--out", str(out), "--no-blend", "--no-report", "--quiet"]
    assert addon.cli.main(args) in (0, 1)
    err = capsys.readouterr().err
    cli = {c["name"]: c for c in json.loads((out / "result.json").read_text())["cameras"]}
    assert sorted(cli) == sorted(c["name"] for c in panel["cameras"])
    for c in panel["cameras"]:  # the same cameras as the panel's, to 1e-6
        assert c["status"] == cli[c["name"]]["status"]
        if c["status"] == "ok":
            np.testing.assert_allclose(_camera_params(c), _camera_params(cli[c["name"]]), rtol=1e-6, atol=1e-9)
    return said, panel, err


def test_principal_point_option_keeps_or_overrides_the_plans_loop_camera_and_says_so(addon, looped, tmp_path, capsys):
    """`plan --close-loop` fits the principal point of the photos of its loop camera (survey.json's
    fit_principal_point: true). Auto keeps that choice (also when each camera is solved alone, the tiles
    gone); Fit and Fixed apply to every photo, and Fixed, overriding the plan's choice, says so naming the
    photos: a report line, a row in the Calibrate panel and the same line from `calibrate --from-blend`, which
    solves the same survey to the same cameras as the panel in each mode."""
    sv = _mod(addon, "bridge.scene_survey")
    cams = looped.skeleton["cameras"]
    loop = sorted(c["name"] for c in cams if c.get("fit_principal_point"))
    assert loop and len(loop) < len(cams), "the sample site's Close Loop plan has a loop camera"
    scene = _open(looped, tmp_path / "survey")
    names = sorted(c["name"] for c in cams)
    for mode, fitted, note in (("AUTO", names, False), ("FIT", names, False), ("FIXED", [], True)):
        scene.domino.principal_point = mode
        ss = sv.scene_survey(scene)
        assert sorted(c["name"] for c in ss.survey["cameras"] if c.get("fit_principal_point")) == fitted, mode
        overriding = [n for n in ss.notes if n.startswith("Principal Point ")]
        assert bool(overriding) == note, (mode, ss.notes)
        if note:  # one line naming every loop photo and what to do
            (line,) = overriding
            assert "fit_principal_point: true" in line and "set Principal Point to Auto" in line, line
            assert all(n in line for n in loop), line
        with view3d():
            log = draw_panels(bpy.context, ["DOMINO_PT_calibrate"])
        rows = [t for k, t, _ in log if k == "label" and ("the plan" in t)]
        if mode == "FIXED":
            assert rows == [f"Fixed overrides the plan's choice on {', '.join(loop)} (Auto keeps it)"], rows
        elif mode == "AUTO":
            assert rows == [f"Kept as the plan says on {', '.join(loop)} (its loop)"], rows
        else:
            assert rows == [], rows
        objs = [o for o in sv.photo_cameras(scene) if sv.has_photo(o)]
        got = []
        survey = sv.survey_from_objects(objs, scene, on_note=got.append)  # what --from-blend solves
        assert sorted(p.name for p in survey.photos if p.fit_principal_point) == fitted, mode
        assert got == ss.notes
    # Calibrate Survey File on the plan's survey.json: the same rule, the file named
    skeleton_file = looped.root / "domino_out" / "survey.json"
    for mode, fitted in (("AUTO", names), ("FIXED", [])):
        scene.domino.principal_point = mode
        fs = sv.file_survey(scene, skeleton_file)
        assert sorted(c["name"] for c in fs.survey["cameras"] if c.get("fit_principal_point")) == fitted, mode
        lines = [n for n in fs.notes if "overrides fit_principal_point: true of survey.json on" in n]
        assert len(lines) == (mode == "FIXED") and all(n in line for line in lines for n in loop), fs.notes
    # each camera solved alone (the plan's tiles gone): Auto fits the loop camera's only, as the plan says
    scene.domino.principal_point = "AUTO"
    for o in list(_mod(addon, "bridge.scene_site").plan_tile_objects(scene)):
        bpy.data.objects.remove(o)
    ss = sv.scene_survey(scene)
    assert "placements" not in ss.survey
    assert sorted(c["name"] for c in ss.survey["cameras"] if c.get("fit_principal_point")) == loop

    # the solves: Fixed holds every principal point at the plan's, the loop photos too, and says so
    nominal = {c["name"]: c["principal_point_px"] for c in cams}
    said, panel, err = _calibrate_both_ways(addon, looped, tmp_path, "FIXED", capsys)
    ok = [c for c in panel["cameras"] if c["status"] == "ok"]
    assert len(ok) >= len(cams) - 1 and panel["summary"]["solver"] == "joint"
    for c in ok:
        np.testing.assert_allclose(c["principal_point_px"], nominal[c["name"]], atol=1e-9)
    for text in (said, err):
        lines = [x for x in text.splitlines() if "Principal Point Fixed overrides fit_principal_point: true" in x]
        assert len(lines) == 1 and all(n in lines[0] for n in loop), text
    # Auto fits them (every photo in the joint solve) and says nothing of an override
    said, panel, err = _calibrate_both_ways(addon, looped, tmp_path, "AUTO", capsys)
    assert "overrides fit_principal_point" not in said + err
    moved = [c for c in panel["cameras"] if c["status"] == "ok" and c["principal_point_px"] != nominal[c["name"]]]
    assert {c["name"] for c in moved} >= {n for n in loop if n in {c["name"] for c in ok}}


def test_solve_options_in_the_panel_are_calibrates_and_from_blend_takes_them(addon, planned, tmp_path, capsys):
    """The Calibrate panel's Solve options are calibrate's --per-camera, --sigma-px and --tolerance-mm: Joint
    Solve off solves each camera alone (Principal Point Auto then holds it), Dot Std is the dots' std the
    uncertainties are computed from, Tolerance decides the verdict. `calibrate --from-blend` on the .blend
    saved so gives the same cameras, verdict and report.html; its own flags win over the .blend's."""
    scene = _open(planned, tmp_path)
    p = scene.domino
    assert (p.joint_solve, p.calib_sigma_px, p.tolerance_mm) == (True, 0.0, 0.0)  # the command line's defaults
    p.joint_solve, p.calib_sigma_px, p.tolerance_mm = False, 0.12, 40.0
    log = draw_panels(bpy.context)
    assert [x[1] for x in log if x[1] in ("joint_solve", "calib_sigma_px", "tolerance_mm")] == [
        "joint_solve",
        "calib_sigma_px",
        "tolerance_mm",
    ]
    capsys.readouterr()
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    said = capsys.readouterr().out
    assert "12 of 12 cameras calibrated (per-camera" in said, said
    calib = tmp_path / "out" / "calibration"
    panel = json.loads((calib / "result.json").read_text())
    assert panel["summary"]["solver"] == "per-camera" and panel["summary"]["tolerance_mm"] == 40.0
    assert panel["summary"]["tolerance_source"] == "the Calibrate panel's Tolerance"  # not the plan's prediction
    written = json.loads((calib / "survey.json").read_text())
    assert written["placements"] and not any(c.get("fit_principal_point") for c in written["cameras"])
    blend = planned.root / "solve_options.blend"  # beside the plan's: its photos are relative to it
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)

    def from_blend(out, *flags):
        capsys.readouterr()
        args = ["calibrate", "--from-blend", str(blend), "--out", str(out), "--no-blend", "--quiet", *flags]
        assert addon.cli.main(args) in (0, 1)
        return json.loads((out / "result.json").read_text())

    cli = from_blend(tmp_path / "batch")
    assert (tmp_path / "batch" / "report.html").is_file()
    for key in ("solver", "tolerance_mm", "tolerance_source", "verdict"):
        assert cli["summary"][key] == panel["summary"][key], key
    by_name = {c["name"]: c for c in cli["cameras"]}
    for c in panel["cameras"]:
        assert c["status"] == by_name[c["name"]]["status"] == "ok"
        np.testing.assert_allclose(_camera_params(c), _camera_params(by_name[c["name"]]), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(c["std"]["position_m"], by_name[c["name"]]["std"]["position_m"], rtol=1e-6)
    # the command line wins: half the dot std halves the dots' share of every camera's std (the held principal
    # point's share does not scale with it: a ratio from 0.5 up); its tolerance; no report
    other = from_blend(tmp_path / "flags", "--sigma-px", "0.06", "--tolerance-mm", "3", "--no-report")
    assert (other["summary"]["tolerance_mm"], other["summary"]["tolerance_source"]) == (3.0, "--tolerance-mm")
    assert not (tmp_path / "flags" / "report.html").exists()
    ratios = []
    for c, o in zip(cli["cameras"], other["cameras"]):
        assert o["status"] == "ok"
        ratios.append(np.asarray(o["std"]["position_m"]) / c["std"]["position_m"])
        assert np.all((ratios[-1] > 0.5 - 1e-6) & (ratios[-1] < 0.999)), (c["name"], ratios[-1])
    assert np.median(ratios) < 0.7, ratios
