"""The panel's other cases, each as a user meets it: an unsaved .blend, importing a calibration over one,
a Shift+D copy of a calibrated camera, files written without the add-on, the camera and floorplan
buttons, exports, bad files, photos from a folder, undo, long jobs (progress, Esc)."""

import importlib
import json
import os
import time
import types

import bpy
import numpy as np
import pytest
from _ui import ESC, TIMER, FakeWindowManager, FakeWorkspace, draw_panels, op, undo, view3d


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _points_survey(addon, tmp_path, n=2):
    """A survey of measured dots (no photos): two cameras, solved per camera in a second."""
    syn = _mod(addon, "core.sim.synthetic")
    survey = syn.points_survey_dict(n, 60)
    p = tmp_path / "points.json"
    p.write_text(json.dumps(survey))
    return p


def _calibrate_points(addon, tmp_path):
    scene = bpy.context.scene
    scene.domino.survey_path = str(_points_survey(addon, tmp_path))
    scene.domino.output_dir = str(tmp_path / "out")
    assert op("calibrate_survey") == {"FINISHED"}
    return scene


# ----------------------------------------------------------------------------- the Output Folder
def test_unsaved_blend_writes_nothing_into_the_working_directory(addon, tmp_path, monkeypatch):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    site = _mod(addon, "core.sim.sample_site").write_sample_site(tmp_path / "site")
    assert op("import_site", filepath=str(site)) == {"FINISHED"}
    cam = bpy.data.objects["cam00"]
    cam.domino.photo_path = str(tmp_path / "cam00.png")
    importlib.import_module("cv2").imwrite(cam.domino.photo_path, np.zeros((480, 640), np.uint8))
    for o in bpy.context.selected_objects:
        o.select_set(False)
    cam.select_set(True)
    for output in ("//domino_out/", "out"):  # the default, and a relative folder without //
        bpy.context.scene.domino.output_dir = output
        for name, kw in (("calibrate_cameras", {}), ("find_grid", {}), ("export_dot_template", {})):
            with pytest.raises(RuntimeError, match="the .blend is not saved"):
                op(name, **kw)
        with pytest.raises(RuntimeError, match="relative to the .blend"):
            op("export_site", filepath="site.json")
    assert op("plan_leapfrog", crew_sheets=False) == {"FINISHED"}  # plans in the scene, writes no file
    assert list(cwd.iterdir()) == []
    # saved: the Output Folder is next to the .blend, and the grid preview is written there
    (tmp_path / "saved").mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "saved" / "site.blend"))
    bpy.context.scene.domino.output_dir = "//domino_out/"
    for o in bpy.context.selected_objects:  # Plan Leapfrog selected its first step's cameras
        o.select_set(False)
    cam.select_set(True)
    assert op("find_grid") == {"FINISHED"}
    assert (tmp_path / "saved" / "domino_out" / "grid_previews" / "cam00.png").is_file()
    assert list(cwd.iterdir()) == []


# ----------------------------------------------------------------------------- importing a calibration
def test_import_opencv_yaml_keeps_the_panel_and_the_residuals(addon, tmp_path, capsys):
    exports = _mod(addon, "core.io.exports")
    rs = _mod(addon, "bridge.result_scene")
    scene = _calibrate_points(addon, tmp_path)
    result = json.loads((tmp_path / "out" / "calibration" / "result.json").read_text())
    rms = {c["name"]: c["rms_px"] for c in result["cameras"]}
    exports.export_opencv_yaml(result, tmp_path / "same.yaml")
    assert op("import_result", filepath=str(tmp_path / "same.yaml")) == {"FINISHED"}
    for name, r in rms.items():
        obj = rs.own_calibrated_camera(scene, name)
        assert abs(obj.domino.calib_rms_px - r) < 1e-6 * r and obj.domino.calib_centre_std_mm > 0  # kept
    # a YAML of one changed camera: that one is updated and says it has no residuals; the other keeps its own
    changed = dict(result, cameras=[dict(result["cameras"][0], f_mm=result["cameras"][0]["f_mm"] * 1.01)])
    exports.export_opencv_yaml(changed, tmp_path / "changed.yaml")
    capsys.readouterr()
    assert op("import_result", filepath=str(tmp_path / "changed.yaml")) == {"FINISHED"}
    assert "cam00: updated from changed.yaml, which has no residuals or std" in capsys.readouterr().out
    c0, c1 = rs.own_calibrated_camera(scene, "cam00"), rs.own_calibrated_camera(scene, "cam01")
    assert c0.domino.calib_rms_px == 0 and c0.domino.calib_solver == "imported"
    assert abs(c1.domino.calib_rms_px - rms["cam01"]) < 1e-6 * rms["cam01"]
    stored = rs.stored_result()
    assert sorted(c["name"] for c in stored["cameras"]) == ["cam00", "cam01"]  # the kept result has both
    # every panel draws with the imported camera active (a result entry without max_px / n_points)
    bpy.context.view_layer.objects.active = c0
    log = draw_panels(bpy.context)
    assert any(k == "op" and i == "domino.calibrate_cameras" for k, i, _ in log)
    assert any(k == "label" and "no residuals" in t for k, t, _ in log)


# ----------------------------------------------------------------------------- ownership by reference
def test_shift_d_copy_of_a_calibrated_camera_is_never_overwritten(addon, tmp_path):
    rs = _mod(addon, "bridge.result_scene")
    scene = _calibrate_points(addon, tmp_path)
    original = rs.own_calibrated_camera(scene, "cam00")
    assert original.name == "cam00"
    for o in bpy.context.selected_objects:
        o.select_set(False)
    original.select_set(True)
    bpy.context.view_layer.objects.active = original
    with view3d():
        bpy.ops.object.duplicate()  # Shift+D
    copy = bpy.context.view_layer.objects.active
    assert copy is not original and copy.get(rs.SOURCE_KEY) == "cam00"
    copy.name = "my camera"
    copy.data.lens = 50.0
    assert op("calibrate_survey") == {"FINISHED"}  # the original is updated, the copy untouched
    assert rs.own_calibrated_camera(scene, "cam00") == original and copy.data.lens == 50.0
    bpy.data.objects.remove(original)
    assert op("calibrate_survey") == {"FINISHED"}  # the original gone: a new one, never the copy
    new = rs.own_calibrated_camera(scene, "cam00")
    assert new is not None and new.name == "cam00" and new != copy
    assert copy.name == "my camera" and copy.data.lens == 50.0


def test_calibrated_blend_written_without_the_addon_is_adopted_on_load(addon, tmp_path, capsys):
    rs = _mod(addon, "bridge.result_scene")
    scene = _calibrate_points(addon, tmp_path)
    for o in rs.calibrated_cameras(scene):  # as `python -m domino_grid calibrate` writes it: no Object.domino
        o.domino.property_unset("role")
        o.domino.property_unset("calib_rms_px")
        del o[rs.ROLE_KEY]
    del scene[rs.REGISTRY_KEY]
    path = tmp_path / "calibrated.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    capsys.readouterr()
    assert op("update_visibility") == {"FINISHED"}
    assert "2 calibrated cameras coloured by RMS" in capsys.readouterr().out
    for name in ("cam00", "cam01"):
        obj = rs.own_calibrated_camera(scene, name)
        assert obj is not None and obj.domino.role == "CALIBRATED_CAMERA" and obj.domino.calib_rms_px > 0
    # a file from before "centre ±" meant the length of the x, y, z std: the value is converted on load
    obj = rs.own_calibrated_camera(scene, "cam00")
    want = obj.domino.calib_centre_std_mm
    obj.domino.calib_centre_std_mm = 1.0  # the old value (the largest axis)
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(path))
    assert abs(rs.own_calibrated_camera(bpy.context.scene, "cam00").domino.calib_centre_std_mm - want) < 1e-3


# ----------------------------------------------------------------------------- buttons that change the scene
def test_add_planned_camera_names_collection_and_render_settings(addon, capsys):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 1234, 567
    assert op("add_planned_camera", preset="paper_6mm") == {"FINISHED"}
    assert op("add_planned_camera", preset="hd_1080p") == {"FINISHED"}
    assert {"cam00", "cam01"} <= set(bpy.data.objects.keys())
    coll = bpy.data.collections["Planned cameras"]
    assert {"cam00", "cam01"} <= set(coll.objects.keys())
    assert (scene.render.resolution_x, scene.render.resolution_y) == (1234, 567)  # not the camera's
    with pytest.raises(RuntimeError, match="an object named 'cam00' exists"):
        op("add_planned_camera", name="cam00")
    assert "cam00.001" not in bpy.data.objects


def test_view_through_camera_undoes_its_render_settings(addon):
    scene = bpy.context.scene
    assert op("add_planned_camera", preset="paper_6mm") == {"FINISHED"}
    scene.render.resolution_x = 1234
    bpy.ops.ed.undo_push(message="before")
    bpy.context.view_layer.objects.active = bpy.data.objects["cam00"]
    assert op("view_through_camera") == {"FINISHED"}
    assert bpy.context.scene.render.resolution_x == 640
    undo()
    assert bpy.context.scene.render.resolution_x == 1234


def test_import_floorplan_never_replaces_silently(addon, tmp_path, capsys):
    cv2 = importlib.import_module("cv2")
    for name in ("a.png", "b.png"):
        cv2.imwrite(str(tmp_path / name), np.full((100, 150, 3), 200, np.uint8))
    assert op("import_floorplan", filepath=str(tmp_path / "a.png")) == {"FINISHED"}
    with pytest.raises(RuntimeError, match="tick Replace Floorplan"):
        op("import_floorplan", filepath=str(tmp_path / "b.png"))
    capsys.readouterr()
    assert op("import_floorplan", filepath=str(tmp_path / "b.png"), replace=True) == {"FINISHED"}
    assert "replaced the floorplan a.png" in capsys.readouterr().out
    plans = [o for o in bpy.context.scene.objects if o.get("domino_floorplan") is not None]
    assert len(plans) == 1 and plans[0]["domino_floorplan"]["image"].endswith("b.png")


def test_export_calibration_names_the_file_it_writes(addon, tmp_path, capsys):
    _calibrate_points(addon, tmp_path)
    capsys.readouterr()
    assert op("export_result", filepath=str(tmp_path / "calib.json"), kind="OPENCV") == {"FINISHED"}
    out = capsys.readouterr().out
    assert str(tmp_path / "calib.yaml") in out and "calib.json" not in out
    assert (tmp_path / "calib.yaml").is_file() and not (tmp_path / "calib.json").exists()


def test_a_round_dot_site_imports_and_exports_with_its_dot_shape(addon, tmp_path):
    """A site file whose target has round dots (docs/file_format.md: the site's target is as in the
    survey): *Import Site* sets the Tiles panel's Dot Shape, *Export Site* writes it back (the site
    reader refused the field before)."""
    path = str(_mod(addon, "core.sim.sample_site").write_sample_site(tmp_path / "site"))
    with open(path, encoding="utf-8") as fh:
        d = json.load(fh)
    d["target"]["dot_shape"] = "round"
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(d, fh)
    assert op("import_site", filepath=path) == {"FINISHED"}
    assert bpy.context.scene.domino.dot_shape == "round"
    out = tmp_path / "exported.json"
    assert op("export_site", filepath=str(out)) == {"FINISHED"}
    assert json.loads(out.read_text())["target"]["dot_shape"] == "round"


def test_import_site_binary_file_is_one_line(addon, tmp_path):
    p = tmp_path / "site.json"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(RuntimeError) as exc:
        op("import_site", filepath=str(p))
    msg = str(exc.value)
    assert "site.json" in msg and "UTF-8" in msg and "Traceback" not in msg and "UnicodeDecodeError" not in msg


# ----------------------------------------------------------------------------- photos from a folder
def test_assign_photos_matches_stems(addon, tmp_path, capsys):
    site = _mod(addon, "core.sim.sample_site").write_sample_site(tmp_path / "site")
    assert op("import_site", filepath=str(site)) == {"FINISHED"}
    cam5 = bpy.data.objects["cam05"].domino
    e = cam5.photo_entries.add()  # a fixed camera's further photo (plan entry cam05.s03)
    e.name, e.step = "cam05.s03", 3
    folder = tmp_path / "shoot"
    folder.mkdir()
    for f in ("cam00.PNG", "cam01.jpg", "cam02.tif", "CAM03.jpeg", "cam04.png", "cam04.jpg", "cam05.png",
              "cam05.s03.tiff", "notes.txt", "extra.png"):  # fmt: skip
        (folder / f).write_bytes(b"x")
    capsys.readouterr()
    assert op("assign_photos", directory=str(folder)) == {"FINISHED"}
    out = capsys.readouterr().out
    got = {o.name: os.path.basename(o.domino.photo_path) for o in bpy.data.objects if o.type == "CAMERA"}
    assert got["cam00"] == "cam00.PNG" and got["cam01"] == "cam01.jpg" and got["cam02"] == "cam02.tif"
    assert got["cam03"] == "CAM03.jpeg" and got["cam05"] == "cam05.png" and got["cam04"] == ""
    assert os.path.basename(cam5.photo_entries[0].photo_path) == "cam05.s03.tiff"
    assert os.path.isabs(cam5.photo_entries[0].photo_path)  # unsaved .blend: absolute
    assert "cam04: 2 files fit (cam04.jpg, cam04.png)" in out
    assert "no photo for cam06, cam07, cam08, cam09, cam10, cam11" in out
    assert "files no camera took: extra.png" in out
    assert "6 of 13 photo entries got a photo from shoot/; 7 without, 1 files unused" in out


def test_further_photos_of_a_fixed_camera_from_the_plan_into_the_survey(addon, tmp_path):
    ssv = _mod(addon, "bridge.scene_survey")
    GridSpec = _mod(addon, "core.target").GridSpec
    site = _mod(addon, "core.sim.sample_site").write_sample_site(tmp_path / "site")
    assert op("import_site", filepath=str(site)) == {"FINISHED"}
    scene = bpy.context.scene
    g = GridSpec(3, 4, (1.2751, 2.0001), (0.0, 0.382), (0.51, 0.0))
    planned = [
        types.SimpleNamespace(name="cam05", step=2, grid=g),
        types.SimpleNamespace(name="cam05.s07", step=7, grid=g),
    ]
    ssv.apply_plan_entries(scene, planned)
    d = bpy.data.objects["cam05"].domino
    assert d.step == 2 and [(e.name, e.step) for e in d.photo_entries] == [("cam05.s07", 7)]
    assert bpy.data.objects["cam04"].domino.step == -1  # not in the plan
    d.photo_path = str(tmp_path / "a.png")
    d.photo_entries[0].photo_path = str(tmp_path / "b.png")
    survey = ssv.scene_survey(scene).survey
    cams = {c["name"]: c for c in survey["cameras"]}
    assert set(cams) == {"cam05", "cam05.s07"}
    assert cams["cam05.s07"]["step"] == 7 and cams["cam05.s07"]["grid"]["origin_m"] == [1.2751, 2.0001]  # exact
    assert cams["cam05"]["camera_id"] == cams["cam05.s07"]["camera_id"] == "cam05"
    assert cams["cam05.s07"]["image"] == str(tmp_path / "b.png")


# ----------------------------------------------------------------------------- panels, tooltips, labels
def test_every_panel_draws_in_every_state(addon, tmp_path):
    from _ui import title_case

    states = []
    states.append(("empty", draw_panels(bpy.context)))
    site = _mod(addon, "core.sim.sample_site").write_sample_site(tmp_path / "site")
    assert op("import_site", filepath=str(site)) == {"FINISHED"}
    bpy.context.view_layer.objects.active = bpy.data.objects["cam00"]
    states.append(("site", draw_panels(bpy.context)))
    assert op("update_coverage") == {"FINISHED"}
    states.append(("coverage", draw_panels(bpy.context)))
    _calibrate_points(addon, tmp_path)
    bpy.context.view_layer.objects.active = bpy.data.objects["cam00.calibrated"]
    states.append(("calibrated", draw_panels(bpy.context)))
    assert op("import_result", filepath=str(tmp_path / "out" / "calibration" / "result.json")) == {"FINISHED"}
    states.append(("imported", draw_panels(bpy.context)))
    for state, log in states:
        drawn = {c for k, c, _ in log if k == "op"}
        assert {
            "domino.import_site",
            "domino.plan_leapfrog",
            "domino.calibrate_cameras",
            "domino.assign_photos",
        } <= drawn
        for kind, text, label in log:
            button = label if kind in ("op", "prop") and text != "domino.show_details" else None
            button = text if kind == "heading" else button
            if button:
                assert title_case(button), (state, kind, text, button)
    cov = dict(states)["coverage"]
    assert ("list", "DOMINO_UL_cameras", 12) in cov
    assert any(k == "list" and c == "DOMINO_UL_coverage_notes" for k, c, _ in cov)
    p = bpy.context.scene.domino
    for short in (p.coverage_summary, p.calibration_summary):
        assert 0 < len(short) <= 40, short


def test_every_property_and_operator_has_a_tooltip_and_a_title_case_label(addon):
    from _ui import title_case

    reg = importlib.import_module(addon.__name__ + ".registration")
    bad = []
    for cls in reg._all_classes:
        if issubclass(cls, bpy.types.PropertyGroup):
            props = cls.bl_rna.properties
        elif issubclass(cls, bpy.types.Operator):
            mod, name = cls.bl_idname.split(".")
            props = getattr(getattr(bpy.ops, mod), name).get_rna_type().properties
            if not title_case(cls.bl_label):
                bad.append(f"{cls.__name__}.bl_label {cls.bl_label!r}")
        else:
            if issubclass(cls, bpy.types.Panel) and not title_case(cls.bl_label):
                bad.append(f"{cls.__name__}.bl_label {cls.bl_label!r}")
            continue
        for p in props:
            if p.identifier in ("rna_type", "name") or p.is_hidden:
                continue
            if not p.description:
                bad.append(f"{cls.__name__}.{p.identifier}: no tooltip")
            if not title_case(p.name):
                bad.append(f"{cls.__name__}.{p.identifier}: label {p.name!r}")
            if p.type == "ENUM":
                for item in p.enum_items:
                    if not item.description or not title_case(item.name):
                        bad.append(f"{cls.__name__}.{p.identifier}[{item.identifier}]: {item.name!r}")
    assert not bad, "\n".join(bad)


def test_every_operator_that_changes_the_scene_has_undo(addon):
    """Operators that only write files or report need no undo step; every other one must have one."""
    reg = importlib.import_module(addon.__name__ + ".registration")
    no_change = {"DOMINO_OT_export_site", "DOMINO_OT_export_result", "DOMINO_OT_show_details"}
    for cls in reg._all_classes:
        if issubclass(cls, bpy.types.Operator) and cls.__name__ not in no_change:
            assert "UNDO" in getattr(cls, "bl_options", set()), cls.__name__


def test_file_menu_entries(addon):
    funcs = [f.__name__ for f in bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()]
    assert "menu_import" in funcs
    assert "menu_export" in [f.__name__ for f in bpy.types.TOPBAR_MT_file_export._dyn_ui_initialize()]


# ----------------------------------------------------------------------------- long jobs
def _fake_job_operator(addon, steps, delay):
    support = _mod(addon, "operators._support")

    class FakeOp(support.JobOperator):
        bl_idname = "domino.fake_job"
        bl_label = "Fake Job"

        def __init__(self):
            self.reports, self.finished = [], None

        def report(self, level, msg):
            self.reports.append((next(iter(level)), msg))

        def prepare(self, context):
            return {"n": steps}

        def work(self, inputs, progress):
            for i in range(inputs["n"]):
                progress(i, inputs["n"], f"step {i}")
                time.sleep(delay)
            return "value"

        def finish(self, context, inputs, value):
            self.finished = value
            return {"FINISHED"}

    return FakeOp


def test_job_operator_runs_in_a_thread_reports_progress_and_esc_cancels(addon):
    ctx = type("C", (), {"window_manager": FakeWindowManager(), "workspace": FakeWorkspace(), "window": None})()
    timer, esc = TIMER, ESC
    FakeOp = _fake_job_operator(addon, 20, 0.01)
    opr = FakeOp()
    assert opr.start_job(ctx) == {"RUNNING_MODAL"}
    assert FakeOp.job_running()
    for _ in range(1000):
        r = opr.modal(ctx, timer)
        if r != {"PASS_THROUGH"}:
            break
        time.sleep(0.005)
    assert r == {"FINISHED"} and opr.finished == "value" and not FakeOp.job_running()
    assert any(t and t.startswith("Fake Job: ") and "Esc cancels" in t for t in ctx.workspace.texts)
    assert ctx.workspace.texts[-1] is None and ctx.window_manager.updates  # status cleared, progress shown
    # Esc: the job stops at its next progress call and changes nothing; the operator waits for it
    # ("stopping") and only then says nothing was changed
    FakeOp2 = _fake_job_operator(addon, 1000, 0.01)
    opr = FakeOp2()
    assert opr.start_job(ctx) == {"RUNNING_MODAL"}
    assert opr.modal(ctx, esc) == {"RUNNING_MODAL"} and "stopping" in ctx.workspace.texts[-1]
    assert not opr.reports
    for _ in range(200):
        r = opr.modal(ctx, timer)
        if r != {"PASS_THROUGH"}:
            break
        time.sleep(0.01)
    assert r == {"CANCELLED"} and opr._job.cancelled and opr.finished is None
    assert opr.reports == [("WARNING", "Fake Job cancelled: nothing was changed")]
    assert ctx.workspace.texts[-1] is None and not FakeOp2.job_running()
    # an Esc after the job's last progress call (it may be putting its outputs in place): the job's
    # work stands, so the operator finishes and says the Esc came too late, never "nothing was changed"
    FakeOp4 = _fake_job_operator(addon, 1, 0)
    opr = FakeOp4()
    assert opr.start_job(ctx) == {"RUNNING_MODAL"}
    opr._job._thread.join(10)
    assert opr.modal(ctx, esc) == {"FINISHED"} and opr.finished == "value"
    assert opr.reports == [("WARNING", "Fake Job: Esc came after the work was done; its results are kept and shown")]
    # a core error in the job is one ERROR report; a bug keeps its traceback
    FakeOp3 = _fake_job_operator(addon, 1, 0)
    errors = importlib.import_module(addon.__name__ + ".core.errors")
    FakeOp3.work = lambda self, inputs, progress: (_ for _ in ()).throw(errors.InputError("bad survey"))
    opr = FakeOp3()
    assert opr.execute(ctx) == {"CANCELLED"} and opr.reports == [("ERROR", "bad survey")]
    FakeOp3.work = lambda self, inputs, progress: 1 / 0
    with pytest.raises(ZeroDivisionError):
        FakeOp3().execute(ctx)


def test_plan_and_calibrate_work_in_a_worker_thread(addon, tmp_path):
    """The operators' core halves never touch bpy: run in a thread they give what execute gives."""
    support = _mod(addon, "operators._support")
    scene = bpy.context.scene
    scene.domino.survey_path = str(_points_survey(addon, tmp_path))
    scene.domino.output_dir = str(tmp_path / "out")
    ss = _mod(addon, "bridge.scene_survey").file_survey(scene, scene.domino.survey_path)
    cls = bpy.types.DOMINO_OT_calibrate_survey
    inputs = {"survey": ss.survey, "out": tmp_path / "out" / "calibration"}
    job = support.Job(lambda progress: cls.work(None, inputs, progress), "calibrate")
    job.start()
    job._thread.join(120)
    assert job.finished and job.error is None, job.error
    assert job.value["run"].result["summary"]["cameras_ok"] == 2
    assert job.state()[0] == 1000
