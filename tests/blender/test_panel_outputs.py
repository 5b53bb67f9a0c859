"""The panel's calibration writes its calibration/ subfolder as `calibrate --out` does (core.io.outputs):
a failed run leaves the previous set whole, a second run while one holds the folder is refused with one
clear line, a killed run's leftovers are cleaned up, and the manifest is `calibrate`'s."""

import errno
import importlib
import json

import bpy
import pytest
from _ui import op


def _mod(addon, name):
    return importlib.import_module(f"{addon.__name__}.{name}")


def _points_survey(addon, path, n=2, seed=60):
    """A survey of measured dots (no photos): ``n`` cameras, solved per camera in a second."""
    syn = _mod(addon, "core.sim.synthetic")
    survey = syn.points_survey_dict(n, seed)
    path.write_text(json.dumps(survey))
    return path


def _snapshot(folder):
    """Every file below ``folder`` (relative path -> bytes)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _first_run(addon, tmp_path):
    scene = bpy.context.scene
    scene.domino.survey_path = str(_points_survey(addon, tmp_path / "points.json"))
    scene.domino.output_dir = str(tmp_path / "out")
    assert op("calibrate_survey") == {"FINISHED"}
    calib = tmp_path / "out" / "calibration"
    return scene, calib


def test_panel_calibration_is_committed_as_calibrates_set(addon, tmp_path):
    outputs = _mod(addon, "core.io.outputs")
    _scene, calib = _first_run(addon, tmp_path)
    manifest = json.loads((calib / outputs.MANIFEST).read_text())
    assert manifest["kind"] == "calibrate" and "Calibrate Survey File" in manifest["command"]
    assert (
        {"survey.json", "result.json", "report.html"}
        <= set(manifest["files"])
        <= set(_mod(addon, "operators.calibrate").PANEL_SET)
    )
    assert sorted(p.name for p in calib.iterdir() if p.name.startswith(".domino-")) == []  # no lock, no staging
    # the command line on the survey the panel wrote gives the same cameras
    cli_out = tmp_path / "cli"
    args = ["calibrate", str(calib / "survey.json"), "--out", str(cli_out), "--no-blend", "--no-report", "--quiet"]
    assert addon.cli.main(args) == 0
    panel = {c["name"]: c for c in json.loads((calib / "result.json").read_text())["cameras"]}
    cli = {c["name"]: c for c in json.loads((cli_out / "result.json").read_text())["cameras"]}
    for name, c in panel.items():
        assert abs(c["f_mm"] - cli[name]["f_mm"]) <= 1e-6 * c["f_mm"]
        assert all(abs(a - b) < 1e-9 for a, b in zip(c["t_cam_world_m"], cli[name]["t_cam_world_m"]))


def test_an_error_mid_run_leaves_the_previous_calibration_whole(addon, tmp_path, monkeypatch):
    scene, calib = _first_run(addon, tmp_path)
    before = _snapshot(calib)
    assert "result.json" in before and "report.html" in before and "survey.json" in before
    # a different survey (3 cameras), whose report cannot be written: the disk fills up after result.json
    _points_survey(addon, tmp_path / "points.json", n=3, seed=80)
    report = _mod(addon, "core.report")

    def disk_full(out, *_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device", str(out / "report.html"))

    monkeypatch.setattr(report, "write_report", disk_full)
    with pytest.raises(RuntimeError) as err:
        op("calibrate_survey")
    msg = str(err.value)
    assert "the disk is full" in msg and str(calib / "report.html") in msg and "Traceback" not in msg, msg
    assert ".domino-staging" not in msg  # the file is named where it was going
    assert _snapshot(calib) == before  # the previous set, byte for byte; no staging folder, no lock
    assert not (calib / "result.json").read_text().count("cam02")
    monkeypatch.undo()
    assert op("calibrate_survey") == {"FINISHED"}  # and the next run goes through
    assert "cam02" in (calib / "result.json").read_text()
    assert json.loads((calib / "survey.json").read_text())["cameras"][2]["name"] == "cam02"


def test_a_second_run_while_the_folder_is_held_is_refused_in_one_line(addon, tmp_path):
    outputs = _mod(addon, "core.io.outputs")
    scene, calib = _first_run(addon, tmp_path)
    before = _snapshot(calib)
    with outputs.RunOutputs(calib, kind="calibrate", command="domino calibrate other.json --out calibration"):
        with pytest.raises(RuntimeError) as err:
            op("calibrate_survey")
    msg = str(err.value)
    assert "Output Folder" in msg and "is in use by another run" in msg and "other.json" in msg, msg
    assert "wait for it to finish" in msg and "Traceback" not in msg and len(msg.strip().splitlines()) == 1
    assert _snapshot(calib) == before
    assert op("calibrate_survey") == {"FINISHED"}  # the lock is gone with the other run


def test_a_killed_runs_leftovers_are_recovered_first(addon, tmp_path):
    """A run killed while it worked leaves its staging folder: the next panel run removes it. One killed
    during its commit leaves a journal: the next run completes that commit first, then its own."""
    outputs = _mod(addon, "core.io.outputs")
    scene, calib = _first_run(addon, tmp_path)
    dead = calib / f"{outputs.STAGING_PREFIX}20260101T000000-deadbeef"
    dead.mkdir()
    (dead / "result.json").write_text("{}")
    half = calib / f"{outputs.STAGING_PREFIX}20260101T000001-0badf00d"
    half.mkdir()
    (half / "killed.txt").write_text("moved in by the recovery")
    (half / outputs.COMMIT_MARK).write_text(json.dumps({"displace": [], "new": ["killed.txt"]}))
    assert op("calibrate_survey") == {"FINISHED"}
    assert not dead.exists() and not half.exists()
    assert (calib / "killed.txt").read_text() == "moved in by the recovery"  # the killed commit was finished
    assert not [p for p in calib.iterdir() if p.name.startswith((outputs.STAGING_PREFIX, outputs.OLD_PREFIX))]
    assert json.loads((calib / "result.json").read_text())["summary"]["cameras_ok"] == 2


def test_a_photo_among_the_outputs_is_refused_before_the_run(addon, tmp_path):
    scene, calib = _first_run(addon, tmp_path)
    before = _snapshot(calib)
    cv2 = importlib.import_module("cv2")
    np = importlib.import_module("numpy")
    photo = calib / "undistorted" / "cam09.png"
    photo.parent.mkdir(exist_ok=True)
    cv2.imwrite(str(photo), np.zeros((480, 640), np.uint8))
    before[str(photo.relative_to(calib))] = photo.read_bytes()
    survey = json.loads((tmp_path / "points.json").read_text())
    survey["cameras"].append(dict(survey["cameras"][0], name="cam09", image=str(photo)))
    del survey["cameras"][-1]["points_px"]
    (tmp_path / "points.json").write_text(json.dumps(survey))
    with pytest.raises(RuntimeError) as err:
        op("calibrate_survey")
    msg = str(err.value)
    assert "photo of cam09" in msg and "move it, or change the Output Folder" in msg, msg
    assert _snapshot(calib) == before


def test_esc_while_writing_leaves_the_previous_calibration_whole(addon, tmp_path):
    """Esc stops the job at its next progress call: the last one comes once every file is staged, before
    the commit; Esc there discards the staged set (the worker thread of a button press, as in the UI)."""
    support = _mod(addon, "operators._support")
    scene, calib = _first_run(addon, tmp_path)
    before = _snapshot(calib)
    _points_survey(addon, tmp_path / "points.json", n=3, seed=80)
    ss = _mod(addon, "bridge.scene_survey").file_survey(scene, scene.domino.survey_path)
    cls = bpy.types.DOMINO_OT_calibrate_survey
    inputs = {"survey": ss.survey, "out": calib}
    job = None

    def work(progress):
        def cb(done, total, message):
            if message.startswith("putting the outputs in place"):  # every file staged
                job.cancel()  # Esc pressed now
            progress(done, total, message)

        return cls.work(None, inputs, cb)

    job = support.Job(work, "calibrate")
    job.start()
    job._thread.join(120)
    assert job.finished and job.cancelled and job.error is None, job.error
    assert _snapshot(calib) == before
