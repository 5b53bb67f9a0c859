"""A stereo rig photographing a hand-held board, calibrated through the panel's buttons (issue 11): the
Bumblebee2 pairs of tests/data/real_photos (two cameras on one rig, each photographing a 4x3 sheet of
square dots held in 6 positions). Two cameras, Add Photos, a Board Pose per photo, Fixed Mount, Two
Radial Terms, Calibrate All Cameras: the same cameras as `calibrate` on the data set's own survey.json,
the boards where the solve put them; Import Calibration of that result shows them too. Find Grid looks at
every photo a camera holds (its own and its further photos), with the same dots as `find-grid` and as
`calibrate` on the panel's survey."""

import importlib
import json
import pathlib
import threading

import bpy
import numpy as np
import pytest
from _ui import ESC, TIMER, ModalContext, draw_panels, op, view3d

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "real_photos" / "bumblebee2_square_stereo"
SIDES = ("left", "right")
SONY = DATA.parent / "sony_dsc_hx5v_square"


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _params(entry):
    """Everything that makes the camera: lens, distortion, principal point, pose."""
    return np.concatenate(
        [
            [entry["f_px"], entry["f_mm"], entry["kappa1_per_mm2"], entry["kappa2_per_mm4"], entry["sx"]],
            entry["principal_point_px"],
            np.ravel(entry["R_cam_world"]),
            entry["t_cam_world_m"],
        ]
    )


def _set_up_rig(tmp_path):
    """What a user does in the panel: the target's sizes, two cameras, their photos and board poses."""
    bpy.ops.wm.read_homefile(use_empty=True)
    p = bpy.context.scene.domino
    p.tile_length_m, p.tile_width_m, p.dot_size_m = 0.12, 0.12, 0.03  # a printed sheet of 30 mm squares
    p.dot_polarity = "dark"
    p.principal_point = "FIT"
    p.output_dir = str(tmp_path / "out")
    for i, side in enumerate(SIDES):
        obj = bpy.data.objects.new(f"{side}01", bpy.data.cameras.new(f"{side}01"))
        bpy.context.scene.collection.objects.link(obj)
        obj.location = (0.12 * i, 0.0, 1.0)  # anywhere: the board, not the scene, fixes where it is
        d = obj.domino
        d.image_width_px, d.image_height_px = 640, 480
        d.grid_rows, d.grid_cols = 4, 3
        d.grid_origin_m, d.grid_row_step_m, d.grid_col_step_m = (0.0, 0.0), (0.0, 0.06), (0.06, 0.0)
        d.board_pose = "pair01"
        d.fixed_mount = True
        d.lens_model = "KAPPA1_KAPPA2"
        bpy.context.view_layer.objects.active = obj
        files = [{"name": f"{side}{k:02d}.jpg"} for k in range(1, 7)]
        assert op("add_photos", directory=str(DATA), files=files) == {"FINISHED"}
        assert bpy.path.abspath(d.photo_path) == str(DATA / f"{side}01.jpg")  # the camera's own photo
        assert [e.name for e in d.photo_entries] == [f"{side}{k:02d}" for k in range(2, 7)]
        for e in d.photo_entries:
            assert (e.grid_rows, e.grid_cols, tuple(e.grid_row_step_m)) == (4, 3, d.grid_row_step_m[:])
            e.board_pose = "pair" + e.name[-2:]
    return bpy.context.scene


def test_stereo_rig_and_hand_held_board_through_the_panel(addon, tmp_path, capsys):
    rs = _mod(addon, "bridge.result_scene")
    scene = _set_up_rig(tmp_path)
    with view3d():
        log = draw_panels(bpy.context, ["DOMINO_PT_calibrate"])
    assert ("prop", "fixed_mount", None) in log and ("prop", "board_pose", None) in log
    assert ("op", "domino.add_photos", None) in log and ("op", "domino.remove_photo", "") in log
    capsys.readouterr()
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "12 of 12 photos calibrated (joint" in out and "6 hand-held board poses" in out, out
    calib = tmp_path / "out" / "calibration"
    panel = json.loads((calib / "result.json").read_text())
    written = {c["name"]: c for c in json.loads((calib / "survey.json").read_text())["cameras"]}
    for name, c in written.items():  # the data set's survey, field for field, but for the camera_id's name
        assert c["camera_id"] == name[:-2] + "01" and c["fixed_pose"] is True and c["lens_model"] == "kappa1_kappa2"
        assert c["board_pose"] == "pair" + name[-2:] and "step" not in c and "position_hint_m" not in c
        assert "pixel_size_mm" not in c and "focal_length_mm" not in c  # a camera of unknown sensor: pixel units
        assert (calib / c["image"]).resolve() == (DATA / f"{name}.jpg").resolve()
    # the same cameras as `calibrate` on the data set's own survey.json, to 1e-6
    cli_out = tmp_path / "cli"
    args = ["calibrate", str(DATA / "survey.json"), "--out", str(cli_out), "--no-blend", "--no-report", "--quiet"]
    assert addon.cli.main(args) == 0
    cli = json.loads((cli_out / "result.json").read_text())
    by_name = {c["name"]: c for c in cli["cameras"]}
    assert sorted(by_name) == sorted(c["name"] for c in panel["cameras"])
    for c in panel["cameras"]:
        assert c["status"] == "ok" and c["board_pose"] == by_name[c["name"]]["board_pose"]
        np.testing.assert_allclose(_params(c), _params(by_name[c["name"]]), rtol=1e-6, atol=1e-9)
    cli_boards = {b["id"]: b for b in cli["board_poses"]}
    assert sorted(cli_boards) == [f"pair{k:02d}" for k in range(1, 7)]
    # the rig's cameras appear as calibrated cameras, the boards as board objects where the solve put them
    for c in panel["cameras"]:
        obj = rs.own_calibrated_camera(scene, c["name"])
        assert obj is not None and obj.domino.role == "CALIBRATED_CAMERA"
        np.testing.assert_allclose(np.array(obj.matrix_world), c["blender_matrix_world"], atol=1e-5)
    _assert_boards(rs, scene, cli_boards, sheets=True)
    # a re-run moves the same board objects (never a second set)
    n_objects = len(bpy.data.objects)
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    assert len(bpy.data.objects) == n_objects
    _assert_boards(rs, scene, cli_boards, sheets=True)
    # Import Calibration: the panel's result (its survey.json beside it sizes the sheets) ...
    bpy.ops.wm.read_homefile(use_empty=True)
    capsys.readouterr()
    assert op("import_result", filepath=str(calib / "result.json")) == {"FINISHED"}
    assert "12 calibrated cameras, 6 hand-held board poses" in capsys.readouterr().out
    _assert_boards(rs, bpy.context.scene, cli_boards, sheets=True)
    # ... and `calibrate`'s (no survey beside it: each board is shown by its axes)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert op("import_result", filepath=str(cli_out / "result.json")) == {"FINISHED"}
    _assert_boards(rs, bpy.context.scene, cli_boards, sheets=False)


def _assert_boards(rs, scene, boards, *, sheets):
    objs = rs.board_objects(scene)
    assert sorted(objs) == sorted(boards)
    for bid, bp in boards.items():
        obj = objs[bid]
        assert obj.type == ("MESH" if sheets else "EMPTY")
        M = np.array(obj.matrix_world)
        np.testing.assert_allclose(M[:3, :3], bp["R_world_board"], atol=1e-5)
        np.testing.assert_allclose(M[:3, 3], bp["t_world_board_m"], atol=1e-5)
        if sheets:  # the sheet covers the 4x3 dots, 60 mm apart, half a pitch beyond
            verts = np.array([tuple(v.co) for v in obj.data.vertices])
            np.testing.assert_allclose(verts.min(axis=0), [-0.03, -0.03, 0.0], atol=1e-6)
            np.testing.assert_allclose(verts.max(axis=0), [0.15, 0.21, 0.0], atol=1e-6)


def test_add_and_remove_photos_name_clashes(addon, tmp_path, capsys):
    scene = _set_up_rig(tmp_path)
    left = bpy.data.objects["left01"]
    bpy.context.view_layer.objects.active = left
    (tmp_path / "right02.jpg").write_bytes((DATA / "right02.jpg").read_bytes())
    (tmp_path / "notes.txt").write_text("not a photo")
    capsys.readouterr()
    with pytest.raises(RuntimeError) as err:
        op("add_photos", directory=str(tmp_path), files=[{"name": "right02.jpg"}, {"name": "notes.txt"}])
    assert "no photo added to left01" in str(err.value)
    out = capsys.readouterr().out
    assert "'right02' is already a photo of right01: rename the file" in out, out
    assert "notes.txt: not a photo file" in out
    assert len(left.domino.photo_entries) == 5
    assert op("remove_photo", entry="left04") == {"FINISHED"}
    assert [e.name for e in left.domino.photo_entries] == ["left02", "left03", "left05", "left06"]
    survey = _mod(addon, "bridge.scene_survey")
    ss = survey.scene_survey(scene)
    assert "left04" not in {c["name"] for c in ss.survey["cameras"]} and len(ss.survey["cameras"]) == 11
    assert "dot_shape" not in ss.survey["target"]  # square, the default
    scene.domino.dot_shape = "round"  # a printed sheet of discs (Tiles panel)
    assert survey.scene_survey(scene).survey["target"]["dot_shape"] == "round"


def _hand_held_camera(tmp_path, n_photos: int):
    """One camera moved by hand around a printed 4x3 sheet (the Sony set), its photos added with Add Photos."""
    bpy.ops.wm.read_homefile(use_empty=True)
    p = bpy.context.scene.domino
    p.tile_length_m, p.tile_width_m, p.dot_size_m = 0.12, 0.12, 0.03
    p.dot_polarity, p.output_dir = "dark", str(tmp_path / "out")
    obj = bpy.data.objects.new("frame01", bpy.data.cameras.new("frame01"))
    bpy.context.scene.collection.objects.link(obj)
    d = obj.domino
    d.image_width_px, d.image_height_px = 640, 480
    d.grid_rows, d.grid_cols = 4, 3
    d.grid_origin_m, d.grid_row_step_m, d.grid_col_step_m = (0.0, 0.0), (0.0, 0.06), (0.06, 0.0)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    files = [{"name": f"frame{k:02d}.jpg"} for k in range(1, n_photos + 1)]
    assert op("add_photos", directory=str(SONY), files=files) == {"FINISHED"}
    return obj


def test_one_camera_many_photos_through_the_panel(addon, tmp_path, capsys):
    """One camera moved by hand around a sheet lying still (the Sony DSC-HX5V set: 14 photos, no board
    poses, no Fixed Mount): one camera, Add Photos, Calibrate All Cameras; the same photos' cameras as
    `calibrate` on the data set's survey.json, to 1e-6, its pixel aspect fitted (Pixel Aspect Auto) and
    shown by the Blender camera; Pixel Aspect Square holds it."""
    obj = _hand_held_camera(tmp_path, 14)
    bpy.context.scene.domino.principal_point = "FIT"
    obj.domino.lens_model = "KAPPA1_KAPPA2"
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "14 of 14 photos calibrated (joint" in out, out
    calib = tmp_path / "out" / "calibration"
    written = json.loads((calib / "survey.json").read_text())["cameras"]
    assert all(c["camera_id"] == "frame01" and "fixed_pose" not in c and "position_hint_m" not in c for c in written)
    panel = json.loads((calib / "result.json").read_text())
    cli_out = tmp_path / "cli"
    args = ["calibrate", str(SONY / "survey.json"), "--out", str(cli_out), "--no-blend", "--no-report", "--quiet"]
    assert addon.cli.main(args) == 0
    cli = {c["name"]: c for c in json.loads((cli_out / "result.json").read_text())["cameras"]}
    assert sorted(cli) == sorted(c["name"] for c in panel["cameras"])
    for c in panel["cameras"]:
        np.testing.assert_allclose(_params(c), _params(cli[c["name"]]), rtol=1e-6, atol=1e-9)
    rs = _mod(addon, "bridge.result_scene")
    assert not rs.board_objects(bpy.context.scene)
    # Pixel Aspect Auto: photos from many poses fit the aspect (fit_sx left out), and the calibrated Blender
    # camera shows it: its lens, sensor and the pixel aspect it sets on the scene give the result's fx, fy
    assert all("fit_sx" not in c for c in written)
    first = panel["cameras"][0]
    assert first["sx"] != 1.0 and abs(1 / first["sx"] - 1.0039) < 3 * first["std"]["sx"]  # OpenCV's fy / fx
    cam_obj = rs.own_calibrated_camera(bpy.context.scene, first["name"])
    _mod(addon, "bridge.cameras").apply_render_settings(bpy.context.scene, cam_obj)
    r, data = bpy.context.scene.render, cam_obj.data
    fx = data.lens * r.resolution_x / data.sensor_width
    fy = fx * r.pixel_aspect_x / r.pixel_aspect_y
    np.testing.assert_allclose([fx, fy], np.diag(first["K_px"])[:2], rtol=1e-5)
    # Pixel Aspect Square: held at 1 (fit_sx false in the survey the panel writes), a worse fit
    obj.domino.pixel_aspect = "SQUARE"
    bpy.context.view_layer.objects.active = obj
    with view3d():
        assert ("prop", "pixel_aspect", None) in draw_panels(bpy.context, ["DOMINO_PT_calibrate"])
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    assert all(c["fit_sx"] is False for c in json.loads((calib / "survey.json").read_text())["cameras"])
    square = json.loads((calib / "result.json").read_text())
    assert all(c["sx"] == 1.0 and "sx" not in c["std"] for c in square["cameras"])
    assert square["summary"]["rms_px"] > panel["summary"]["rms_px"]


# ----------------------------------------------------------------------------- Find Grid on every photo
def test_find_grid_on_every_photo_of_a_camera(addon, tmp_path, capsys):
    obj = _hand_held_camera(tmp_path, 4)
    d = obj.domino
    assert [e.name for e in d.photo_entries] == ["frame02", "frame03", "frame04"]
    d.photo_entries["frame03"].grid_rows = 5  # this photo shows 4 rows: not found, the others kept
    capsys.readouterr()
    assert op("find_grid") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "grid found in 3/4 photos" in out, out
    missed = [line for line in out.splitlines() if "frame03: not found" in line]
    assert len(missed) == 1, out  # the photo named in one line
    assert d.grid_status.startswith("found 4x3 (dark dots)")
    assert d.photo_entries["frame02"].grid_status.startswith("found 4x3")
    assert d.photo_entries["frame04"].grid_status.startswith("found 4x3")
    assert d.photo_entries["frame03"].grid_status.startswith("not found:")
    assert all(e.grid_candidates > 0 for e in d.photo_entries)
    previews = tmp_path / "out" / "grid_previews"
    assert all((previews / f"frame{k:02d}.png").is_file() for k in range(1, 5))
    bg = obj.data.background_images[0]
    assert pathlib.Path(bg.image.filepath).name == "frame01.png"  # the camera's own photo's dots behind it
    with view3d():  # the panel shows each further photo's outcome
        log = draw_panels(bpy.context, ["DOMINO_PT_calibrate"])
    labels = [x[1] for x in log if x[0] == "label"]
    assert any("frame02: found 4x3" in t for t in labels) and any("frame03: Grid Not Found" in t for t in labels)

    # the same dots as `find-grid` on each photo, and as `calibrate` finds them on the panel's survey
    cli_json = tmp_path / "cli.json"
    args = ["find-grid", *(str(SONY / f"frame{k:02d}.jpg") for k in (1, 2, 4)), "--rows", "4", "--cols", "3"]
    args += ["--polarity", "dark", "--tile-length-m", "0.12", "--tile-width-m", "0.12", "--dot-size-m", "0.03"]
    assert addon.cli.main([*args, "--json", str(cli_json)]) == 0
    cli = {pathlib.Path(g["image"]).stem: g for g in json.loads(cli_json.read_text())}
    ss = _mod(addon, "bridge.scene_survey").scene_survey(bpy.context.scene)
    survey = _mod(addon, "core.io.survey").parse_survey(ss.survey, path=None)
    run_ = _mod(addon, "core.pipeline").calibrate_survey(survey)
    calib = {o.name: o for o in run_.photos}
    for name in ("frame01", "frame02", "frame04"):
        panel = json.loads((previews / f"{name}.json").read_text())
        assert panel["found"] and panel["format"] == "domino-grid/1"
        np.testing.assert_array_equal(panel["points_px"], cli[name]["points_px"])
        # the same noise and the same lens read from the dots (the Sony's: 0.08-0.11, docs/file_format.md)
        assert (panel["noise_px"], panel["lens_kappa1"]) == (cli[name]["noise_px"], cli[name]["lens_kappa1"])
        assert panel["lens_kappa1"] is not None and 0.05 < panel["lens_kappa1"] < 0.15
        np.testing.assert_array_equal(np.array(panel["points_px"]), calib[name].detection.points_px)
    assert calib["frame03"].status == "failed" and "grid not found" in calib["frame03"].error


def test_find_grid_names_a_missing_photo_and_keeps_the_others(addon, tmp_path, capsys):
    obj = _hand_held_camera(tmp_path, 3)
    obj.domino.photo_entries["frame02"].photo_path = str(tmp_path / "gone.jpg")
    capsys.readouterr()
    assert op("find_grid") == {"FINISHED"}
    out = capsys.readouterr().out
    assert "grid found in 2/3 photos" in out and "frame02: " in out and "gone.jpg" in out, out
    assert obj.domino.photo_entries["frame03"].grid_status.startswith("found 4x3")
    assert not (tmp_path / "out" / "grid_previews" / "frame02.png").exists()


def _find_grid_driver(stop_at: int, reached: threading.Event, go: threading.Event):
    """Find Grid's own prepare / work / finish and the modal job of operators/_support, driven by hand (headless
    Blender runs no event loop): its work holds before the photo ``stop_at`` (0-based) until ``go``, having
    set ``reached``."""
    op_cls = bpy.types.DOMINO_OT_find_grid

    class Driver:
        bl_idname, bl_label = op_cls.bl_idname, op_cls.bl_label

        def __init__(self):
            self.reports = []

        def report(self, level, msg):
            self.reports.append((next(iter(level)), msg))

        def work(self, inputs, progress):
            def held(done, total, message):
                if done == stop_at:
                    reached.set()
                    assert go.wait(60)
                progress(done, total, message)

            return op_cls.work(self, inputs, held)

    for name in ("prepare", "finish", "start_job", "modal", "_end_ui", "_conclude", "_busy"):
        setattr(Driver, name, getattr(op_cls, name))
    return Driver()


def _run_until_held(opr, ctx, reached):
    assert opr.start_job(ctx) == {"RUNNING_MODAL"}
    for _ in range(6000):
        assert opr.modal(ctx, TIMER) == {"PASS_THROUGH"}
        if reached.wait(0.01):
            return
    raise AssertionError("the job never reached the photo to stop at")


def _cancel(opr, ctx, go):
    assert opr.modal(ctx, ESC) == {"RUNNING_MODAL"}  # stopping: the worker has not stopped yet
    assert not opr.reports
    go.set()
    opr._job._thread.join(60)
    assert opr.modal(ctx, TIMER) == {"CANCELLED"}
    assert opr._job.finished and opr._job.cancelled, opr._job.error
    assert not bpy.types.DOMINO_OT_find_grid.job_running()


def _grid_state(obj):
    d = obj.domino
    own = [("frame01", d.grid_status, d.grid_candidates)]
    return own + [(e.name, e.grid_status, e.grid_candidates) for e in d.photo_entries]


def test_find_grid_esc_changes_nothing_and_a_second_run_works(addon, tmp_path, capsys):
    """Esc during Find Grid on 5 photos, after 2 of them: no photo gets an outcome, no preview is written (the
    two looked at stay in the staging folder, which goes), nothing is shown behind the camera, one report line
    says so. Then Find Grid works; a run cancelled after it (one photo's Rows changed and looked at) leaves
    every outcome and preview of the run before, byte for byte."""
    obj = _hand_held_camera(tmp_path, 5)
    previews = tmp_path / "out" / "grid_previews"
    staging = _mod(addon, "operators.grid").staging_dir(previews)
    before = _grid_state(obj)
    assert [s for _, s, _ in before] == [""] * 5
    reached, go = threading.Event(), threading.Event()
    opr, ctx = _find_grid_driver(2, reached, go), ModalContext()
    _run_until_held(opr, ctx, reached)
    # the job runs in its thread: progress per photo in the status bar, two photos' previews staged only
    assert any(
        t and "finding the grid in the photo of frame02" in t and "Esc cancels" in t for t in ctx.workspace.texts
    )
    assert sorted(p.name for p in staging.iterdir()) == ["frame01.json", "frame01.png", "frame02.json", "frame02.png"]
    assert not list(previews.glob("*.png"))
    _cancel(opr, ctx, go)
    assert opr.reports == [("WARNING", "Find Grid cancelled: nothing was changed")]
    assert _grid_state(obj) == before and not obj.data.background_images
    assert sorted(p.name for p in previews.iterdir()) == []  # the staged previews gone with the run
    assert ctx.workspace.texts[-1] is None  # the status bar cleared

    # a second run works (a staging folder left by a Blender that quit mid-run: the next run clears it)
    staging.mkdir()
    (staging / "frame09.png").write_bytes(b"left by a Blender that quit mid-run")
    capsys.readouterr()
    assert op("find_grid") == {"FINISHED"}
    assert "grid found in 5/5 photos" in capsys.readouterr().out
    done = _grid_state(obj)
    assert all(s.startswith("found 4x3") and n > 0 for _, s, n in done)
    assert not staging.exists() and sorted(p.stem for p in previews.glob("*.png")) == [
        f"frame{k:02d}" for k in range(1, 6)
    ]
    files = {p.name: p.read_bytes() for p in previews.iterdir()}
    assert pathlib.Path(obj.data.background_images[0].image.filepath).name == "frame01.png"

    # cancelled after frame03 was looked at with 5 rows (not found, were it kept): the first run's state stays
    obj.domino.photo_entries["frame03"].grid_rows = 5
    reached, go = threading.Event(), threading.Event()
    opr = _find_grid_driver(3, reached, go)
    _run_until_held(opr, ctx, reached)
    assert (staging / "frame03.png").is_file()
    _cancel(opr, ctx, go)
    assert _grid_state(obj) == done
    assert {p.name: p.read_bytes() for p in previews.iterdir()} == files
    assert opr.reports == [("WARNING", "Find Grid cancelled: nothing was changed")]


def test_calibrate_from_blend_on_a_rig_gives_the_panel_cameras(addon, tmp_path, capsys):
    """`calibrate --from-blend` on the saved rig (two Fixed Mount cameras, each with further photos; one of them
    without its own Photo): the same photos and cameras as the panel's Calibrate All Cameras, to 1e-6."""
    _set_up_rig(tmp_path)
    right = bpy.data.objects["right01"].domino
    right.photo_path = ""  # its further photos still calibrate it (the panel takes them)
    assert op("calibrate_cameras", scope="ALL") == {"FINISHED"}
    assert "11 of 11 photos calibrated (joint" in capsys.readouterr().out
    panel = json.loads((tmp_path / "out" / "calibration" / "result.json").read_text())
    blend = tmp_path / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    out = tmp_path / "batch"
    assert addon.cli.main(["calibrate", "--from-blend", str(blend), "--out", str(out), "--no-report", "--quiet"]) == 0
    batch = {c["name"]: c for c in json.loads((out / "result.json").read_text())["cameras"]}
    assert sorted(batch) == sorted(c["name"] for c in panel["cameras"])
    for c in panel["cameras"]:
        assert c["status"] == batch[c["name"]]["status"] == "ok"
        np.testing.assert_allclose(_params(c), _params(batch[c["name"]]), rtol=1e-6, atol=1e-9)
    assert (out / "calibrated.blend").is_file()
