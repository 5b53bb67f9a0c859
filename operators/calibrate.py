"""Calibration operators: photos from a folder, calibrate the scene's cameras, calibrate a survey file.

One calibration path (bridge/scene_survey.py builds the survey, core/calib/session.py checks the
photos and writes it, core.pipeline.calibrate_survey solves it): *Calibrate* solves the survey the
scene describes (jointly with the planned tile placements whenever the scene has them, with every
camera that has a photo) and creates or updates the calibrated cameras of the selected cameras (or
of all); *Calibrate Survey File* solves a survey file, the photos it does not name taken from the
scene. Both write the survey they solved, result.json, report.html and the undistorted photos into
the Output Folder's ``calibration`` subfolder, so ``calibrate calibration/survey.json`` gives the same
cameras. They write it as ``calibrate --out`` does (core.io.outputs.RunOutputs, docs/promises.md):
checked before any photo is read, locked for the run (a second run, from this Blender or another,
is refused naming the first), staged and put in place at the end, so a failed, cancelled or
killed run leaves the previous set whole. A camera that cannot be calibrated is named with the
reason and left out; the others are solved.
"""

from __future__ import annotations

import os
from pathlib import Path

import bpy
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, StringProperty

from ..bridge import result_scene, scene_survey
from ..commands.calibrate import CALIBRATE_SET, UNDISTORTED_DIR, undistorted_photos, write_outputs
from ..commands.calibrate import NAME as CALIBRATE_KIND
from ..core.calib.session import PHOTO_SUFFIXES, assemble_survey, centre_std_mm, match_photos, photo_digest
from ..core.errors import DominoError, InputError
from ..core.io.outputs import MANIFEST, RunOutputs, check_no_overlap, check_output_dir
from ..core.pipeline import PipelineOptions, calibrate_survey
from ._support import (
    CALIBRATION_SUBFOLDER,
    OutputFolderJob,
    blend_path,
    fail,
    output_folder,
    report_lines,
    sub_progress,
    user_path,
)

SURVEY_FILE = "survey.json"
#: How the messages of the run's outputs name the folder.
OUTPUT_FLAG = "Output Folder"

_HINTS = {
    "missing": "set its Photo (or run Assign Photos)",
    "unreadable": "replace the photo (PNG, JPEG or TIFF)",
    "size": "use the full-size photo, or fix Width and Height (Cameras panel)",
    "grid": "fix its Step and grid (Calibrate panel), or the tile objects of that step",
}


def camera_line(entry: dict, solver: str) -> str:
    """One calibrated camera in a short line: RMS, centre std (length of its x, y, z std), floor std."""
    c = centre_std_mm(entry)
    line = f"{entry['name']}: {entry['rms_px']:.2f} px RMS"
    if c is not None:
        line += f", centre ± {c:.0f} mm" + (" (relative to its grid)" if solver == "per-camera" else "")
    if entry.get("world_std_mm"):
        line += f", floor ± {entry['world_std_mm']:.1f} mm"
    return line


def _failure_line(entry: dict) -> str:
    err = entry.get("error") or "not solved"
    hint = ""
    if err.startswith("grid not found"):
        hint = ": check Rows and Columns (Calibrate panel), then Find Grid shows what the finder sees"
    return f"{entry['name']}: {err}{hint}"


#: What a panel calibration writes at the top of the calibration subfolder: `calibrate`'s set and the
#: survey it solved (the manifest's kind is `calibrate`'s too: a run of either replaces the other's set).
PANEL_SET = (*CALIBRATE_SET, SURVEY_FILE)


def run_inputs(survey: dict, survey_file: str | None = None) -> list[tuple[str, str]]:
    """(description, path) of a panel calibration's input files: the survey file it was given, every photo."""
    ins = [("survey file", survey_file)] if survey_file else []
    ins += [(f"photo of {c['name']}", str(c["image"])) for c in survey.get("cameras", []) if c.get("image")]
    return ins


def check_outputs(out: Path, inputs: list[tuple[str, str]]) -> None:
    """Preflight of the calibration subfolder (core.io.outputs): writable, short enough, and no input among
    the files the run replaces (InputError naming the input and what to change)."""
    check_output_dir(out, flag=OUTPUT_FLAG)
    items = [(n, str(out / n), n in ("report_files", UNDISTORTED_DIR)) for n in PANEL_SET]
    items.append(("manifest", str(out / MANIFEST), False))
    try:
        check_no_overlap(inputs, items)
    except InputError as exc:  # the panel has no output path to choose: the input moves, or the Output Folder
        raise InputError(
            str(exc).replace("choose another output path", "move it, or change the Output Folder")
        ) from None


class _CalibrateJob(OutputFolderJob):
    """The shared steps of the two calibration operators (a mixin, not an operator)."""

    def _make_inputs(self, context, ss, out: Path, update, survey_file: str | None = None) -> dict | set:
        inputs = run_inputs(ss.survey, survey_file)
        try:
            check_outputs(out, inputs)
        except DominoError as exc:
            return fail(self, exc)
        in_survey = {c.get("name") for c in ss.survey.get("cameras", [])}
        if not in_survey or not in_survey & (set(ss.scope) - set(ss.no_photo if update is not None else ())):
            for name, why in ss.left_out:
                if name in set(ss.scope):
                    self.report({"WARNING"}, why)
            what = "selected camera" if update is not None else "camera"
            return fail(self, InputError(f"no {what} can be calibrated: see the messages above", path="scene"))
        scene = context.scene
        prev_digests = {}
        for name in ss.scope:
            own = result_scene.own_calibrated_camera(scene, name)
            if own is not None and own.get(result_scene.DIGEST_KEY):
                prev_digests[name] = own[result_scene.DIGEST_KEY]
        # the panel's Missing Dots, Joint Solve, Dot Std and Tolerance
        opts, tolerance_mm, tolerance_by = scene_survey.calibration_options(scene)
        return {
            "survey": ss.survey,
            "ss": ss,
            "out": out,
            "update": update,
            "previous": result_scene.stored_result(),
            "prev_digests": prev_digests,
            "inputs": inputs,
            "options": opts,
            "tolerance_mm": tolerance_mm,
            "tolerance_given_by": tolerance_by,
            "command": f"Blender {bpy.data.filepath or '(unsaved .blend)'}: {self.bl_label}"[:300],
        }

    def work(self, inputs, progress):
        """The run, through core.io.outputs.RunOutputs as `calibrate`'s (no bpy; ``self`` unused): the
        subfolder's lock held, a killed run's leftovers recovered, every file written into a staging
        folder, the set put in place at the end (an error on the way leaves the previous set)."""
        out: Path = inputs["out"]
        command = inputs.get("command", "Blender: calibrate")
        with RunOutputs(
            out,
            kind=CALIBRATE_KIND,
            command=command,
            known=PANEL_SET,
            inputs=inputs.get("inputs", ()),
            flag=OUTPUT_FLAG,
        ) as ro:
            survey, left = assemble_survey(
                inputs["survey"], ro.staging / SURVEY_FILE, final_folder=out, progress=sub_progress(progress, 0, 0.05)
            )
            digests = {c.name: photo_digest(c.image_path) for c in survey.photos if c.image_path}
            opts = inputs.get("options") or PipelineOptions()
            run_ = calibrate_survey(survey, opts, progress=sub_progress(progress, 0.05, 0.85))
            progress(860, 1000, "writing result.json, the undistorted photos and report.html")
            # what `calibrate` writes (the verdict in result.json's summary, report.html), no .blend: the
            # scene is it; the report compares with the previous result.json still in place
            verdict = write_outputs(
                run_,
                ro.staging,
                blend=False,
                report=True,
                previous_dir=out,
                tolerance_mm=inputs.get("tolerance_mm"),
                tolerance_given_by=inputs.get("tolerance_given_by", "--tolerance-mm"),
            )
            progress(1000, 1000, f"putting the outputs in place in {out}")  # Esc's last chance: no call after
            ro.commit()
        photos = undistorted_photos(run_.result, out)
        return {"run": run_, "left": left, "photos": photos, "digests": digests, "verdict": verdict}

    def finish(self, context, inputs, value):
        scene = context.scene
        ss, run_, out = inputs["ss"], value["run"], inputs["out"]
        result = run_.result
        solver = result["summary"].get("solver", "")
        update = inputs["update"]
        asked = set(ss.scope)
        scope = set(asked)
        skipped = []
        if update is not None:  # a selected camera without a photo is skipped with a note, not a failure
            skipped = [why for n, why in ss.left_out if n in ss.no_photo and n in scope]
            scope -= set(ss.no_photo)
        ok = {c["name"]: c for c in result["cameras"] if c["status"] == "ok"}
        names = [n for n in ok if update is None or n in update]
        result_scene.add_run_cameras(
            scene, run_, value["photos"], names=None if update is None else names, digests=value["digests"]
        )
        boards = result_scene.add_board_poses(scene, run_) if run_.network is not None else []
        failures = [(n, why) for n, why in ss.left_out if n in scope]
        failures += [(x.name, f"{x.name}: {x.reason}: {_HINTS.get(x.kind, '')}") for x in value["left"]]
        failures += [(c["name"], _failure_line(c)) for c in result["cameras"] if c["status"] != "ok"]
        failures = [(n, why) for n, why in failures if n in scope]
        aside = [why for n, why in ss.left_out if n not in asked]  # left out of the joint solve, not asked for
        aside += [f"{x.name}: {x.reason}: left out of the solve" for x in value["left"] if x.name not in asked]
        report_lines(self, [camera_line(ok[n], solver) for n in names if n in scope])
        # a photo whose grid lacked a dot or two (core.pipeline: "... not found (...): solved from 19 of 20")
        holed = [f"{n}: {w}" for n in names if n in scope for w in ok[n].get("warnings", ()) if "solved from" in w]
        report_lines(self, holed, "WARNING")
        report_lines(self, [why for _, why in failures], "WARNING")
        report_lines(self, [f"{w}: skipped" for w in skipped] + ss.notes + aside)
        if boards:
            self.report({"INFO"}, f"{len(boards)} hand-held board poses where the solve put them (Boards (as solved))")
        if result["summary"].get("joint_error"):
            self.report({"WARNING"}, f"joint solve: {result['summary']['joint_error']}")
        changes = self._changes(inputs, value, names)
        if changes:
            self.report({"INFO"}, changes)
        n_ok = sum(1 for n in names if n in scope)
        # a fixed camera's further photos (<camera>.sNN) are photos, not cameras: count what was solved
        further = any(not e.main for n, e in ss.entries.items() if n in scope)
        what = ("selected " if update is not None else "") + ("photos" if further else "cameras")
        verdict = value["verdict"]
        head = f"{verdict.word}: {n_ok} of {len(scope)} {what} calibrated ({solver}"
        if result["summary"].get("rms_px") is not None:
            head += f", {result['summary']['rms_px']:.2f} px RMS"
        if verdict.joint_dot_std_rms_mm is not None:
            head += f", floor ± {verdict.joint_dot_std_rms_mm:.1f} mm, tolerance {verdict.tolerance.value_mm:.1f} mm"
        head += ")"
        line = head + (f"; {failures[0][1]}" if failures else "")
        if len(failures) > 1:
            line += f" (+{len(failures) - 1} more above)"
        report_lines(self, [f"{verdict.word}: {r}" for r in verdict.reasons], "WARNING", limit=8)
        p = scene.domino
        p.calibration_summary = f"{verdict.word} {n_ok}/{len(scope)} calibrated ({solver})"
        p.calibration_detail = f"{line}; wrote {out} (report.html)"
        self.report({"WARNING"} if failures or verdict.word != "PASS" else {"INFO"}, line)
        return {"FINISHED"}

    def _changes(self, inputs, value, names) -> str:
        """What a re-run changed: new photos, and the cameras whose centre, RMS or floor error moved beyond
        their noise (core.report.verdict.compare_with_previous)."""
        from ..core.report.verdict import compare_with_previous

        prev = inputs["previous"]
        if not prev:
            return ""
        new_photos = [
            n for n in names if n in inputs["prev_digests"] and value["digests"].get(n) != inputs["prev_digests"][n]
        ]
        _overall, changes = compare_with_previous(value["run"].result, prev)
        moved = [c for c in changes if c.name in set(names) and c.what not in ("new in this run", "not in this run")]
        if not new_photos and not moved:
            return ""
        parts = [f"new photo for {', '.join(new_photos)}"] if new_photos else []
        parts += [f"{c.name}: {c.what}" for c in moved[:4]]
        if len(moved) > 4:
            parts.append(f"{len(moved) - 4} more cameras changed")
        if not moved:
            parts.append("no camera changed beyond its noise")
        return "re-solved: " + "; ".join(parts)


class DOMINO_OT_calibrate_cameras(_CalibrateJob, bpy.types.Operator):
    """Calibrate from the scene: the joint solve with the planned tiles and every camera that has a photo,
    creating or updating the calibrated cameras of the selected cameras (or of all). Writes the survey it
    solved and result.json into the Output Folder's calibration subfolder. Esc cancels"""

    bl_idname = "domino.calibrate_cameras"
    bl_label = "Calibrate Selected Cameras"
    bl_options = {"REGISTER", "UNDO"}

    scope: EnumProperty(
        name="Cameras",
        default="SELECTED",
        description="Which calibrated cameras to create or update (every camera with a photo is solved)",
        items=(
            ("SELECTED", "Selected", "The selected cameras (a selected calibrated camera stands for its photo)"),
            ("ALL", "All", "Every camera with a photo"),
        ),
    )

    @classmethod
    def poll(cls, context):
        if cls.job_running():
            cls.poll_message_set("a calibration is running")
            return False
        return any(o.type == "CAMERA" for o in context.scene.objects)

    def prepare(self, context):
        scene = context.scene
        try:
            out = output_folder(scene, CALIBRATION_SUBFOLDER)
            update, notes = None, []
            if self.scope == "SELECTED":
                update, notes = scene_survey.selected_entry_names(context)
                for n in notes:
                    self.report({"INFO"}, n)
                if not update:
                    raise InputError(
                        "select the cameras to calibrate (a planned camera, or a camera with a Photo), "
                        "or use Calibrate All Cameras",
                        path="scene",
                    )
            ss = scene_survey.scene_survey(scene, scope=update)
        except DominoError as exc:
            return fail(self, exc)
        return self._make_inputs(context, ss, out, None if update is None else set(update))


class DOMINO_OT_calibrate_survey(_CalibrateJob, bpy.types.Operator):
    """Calibrate every camera of the Survey File (e.g. the plan's survey.json; jointly with its tile
    placements); photos it does not name come from the scene's cameras. Esc cancels"""

    bl_idname = "domino.calibrate_survey"
    bl_label = "Calibrate Survey File"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if cls.job_running():
            cls.poll_message_set("a calibration is running")
            return False
        return bool(context.scene.domino.survey_path)

    def prepare(self, context):
        scene = context.scene
        try:
            path = str(user_path(scene.domino.survey_path))
            ss = scene_survey.file_survey(scene, path)
            out = output_folder(scene, CALIBRATION_SUBFOLDER)
            if os.path.realpath(path) == os.path.realpath(out / "survey.json"):
                raise InputError(
                    "is the calibration's own output: choose the plan's survey.json, or another Output Folder",
                    path=path,
                )
        except DominoError as exc:
            return fail(self, exc)
        return self._make_inputs(context, ss, out, None, survey_file=path)


class DOMINO_OT_assign_photos(bpy.types.Operator):
    """Set each camera's Photo to the file in a folder whose name is the camera's (cam07.png for cam07;
    png, jpg, jpeg, tif, tiff, any case); further photos of a fixed camera match their own names (cam07.s05)"""

    bl_idname = "domino.assign_photos"
    bl_label = "Assign Photos"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(
        name="Folder", subtype="DIR_PATH", default="", description="The folder holding one photo per camera"
    )
    filter_folder: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    filter_image: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    replace: BoolProperty(
        name="Replace Photos Set",
        default=True,
        description="Also replace a Photo already set when the folder has a file of that name",
    )

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        folder = os.path.abspath(bpy.path.abspath(self.directory)) if self.directory else ""
        if not folder or not os.path.isdir(folder):
            return fail(self, InputError(f"'{self.directory}' is not a folder: choose the folder of the photos"))
        entries = {}
        holders = {}
        for obj in scene_survey.photo_cameras(context.scene):
            holders[obj.name] = obj.domino
            for e in obj.domino.photo_entries:
                holders[e.name] = e
            entries.update({e.name: e for e in scene_survey.photo_entries(obj)})
        if not entries:
            return fail(self, InputError("no planned camera in the scene: import a site first", path="scene"))
        m = match_photos(list(entries), os.listdir(folder))
        kept = []
        for name, fname in m.matched.items():
            h = holders[name]
            new = blend_path(os.path.join(folder, fname))
            if h.photo_path and not self.replace and os.path.abspath(bpy.path.abspath(h.photo_path)) != new:
                kept.append(name)
                continue
            if bpy.path.abspath(h.photo_path) != bpy.path.abspath(new):
                h.photo_path = new
                if hasattr(h, "grid_status"):
                    h.grid_status = ""
        for name, files in m.ambiguous.items():
            self.report({"WARNING"}, f"{name}: {len(files)} files fit ({', '.join(files)}): remove one or set Photo")
        if m.unmatched:
            self.report({"WARNING"}, f"no photo for {', '.join(m.unmatched)} in {folder}")
        if m.unused:
            self.report(
                {"INFO"}, f"files no camera took: {', '.join(m.unused[:20])}{' ...' if len(m.unused) > 20 else ''}"
            )
        if kept:
            self.report({"INFO"}, f"kept the Photo already set for {', '.join(kept)} (Replace Photos Set is off)")
        n = len(m.matched) - len(kept)
        level = {"WARNING"} if m.unmatched or m.ambiguous else {"INFO"}
        word = "cameras" if all(e.main for e in entries.values()) else "photo entries"  # with further photos
        self.report(
            level,
            f"{n} of {len(entries)} {word} got a photo from {Path(folder).name}/; "
            f"{len(m.unmatched) + len(m.ambiguous)} without, {len(m.unused)} files unused",
        )
        return {"FINISHED"}


def _photo_camera(context):
    """The active camera whose photos calibrate it (raises InputError naming what to select)."""
    obj = context.active_object
    if obj is None or obj.type != "CAMERA" or scene_survey.is_calibrated_camera(obj):
        raise InputError(
            "select the camera that took the photos (not a calibrated camera): Add Photos adds them to it",
            path="scene",
        )
    return obj


class DOMINO_OT_add_photos(bpy.types.Operator):
    """Add photos to the active camera, one photo entry each, named after its file (left02.jpg: left02), with
    the camera's grid: a stereo rig's or a hand-held camera's photos of a board (set each one's Board Pose).
    A file named as the camera is its own Photo"""

    bl_idname = "domino.add_photos"
    bl_label = "Add Photos"
    bl_options = {"REGISTER", "UNDO"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH", default="", description="The photos' folder")
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={"HIDDEN", "SKIP_SAVE"})
    filter_folder: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})
    filter_image: BoolProperty(default=True, options={"HIDDEN", "SKIP_SAVE"})

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == "CAMERA" and not scene_survey.is_calibrated_camera(obj)

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        try:
            obj = _photo_camera(context)
        except InputError as exc:
            return fail(self, exc)
        folder = os.path.abspath(bpy.path.abspath(self.directory)) if self.directory else ""
        names = sorted(f.name for f in self.files if f.name)
        if not folder or not os.path.isdir(folder) or not names:
            return fail(self, InputError("choose one or more photo files (png, jpg, jpeg, tif, tiff)"))
        d = obj.domino
        own = {e.name: e for e in d.photo_entries}
        taken = {n: e.object_name for n, e in scene_survey.all_photo_entries(context.scene).items()}
        taken.update({o.name: o.name for o in context.scene.objects if o.type == "CAMERA" and o is not obj})
        added, updated, refused = [], [], []
        for fname in names:
            stem, ext = os.path.splitext(fname)
            path = os.path.join(folder, fname)
            if ext.lower() not in PHOTO_SUFFIXES or not os.path.isfile(path):
                refused.append(f"{fname}: not a photo file (png, jpg, jpeg, tif, tiff)")
                continue
            if stem == obj.name:
                d.photo_path = blend_path(path)
                updated.append(stem)
                continue
            if stem in own:
                own[stem].photo_path = blend_path(path)
                updated.append(stem)
                continue
            if stem in taken:
                refused.append(f"{fname}: '{stem}' is already a photo of {taken[stem]}: rename the file")
                continue
            e = d.photo_entries.add()
            e.name = stem
            e.planned = False  # added by hand: a new Plan Leapfrog keeps it (set, not left at its default)
            e.photo_path = blend_path(path)
            e.step = d.step
            e.grid_rows, e.grid_cols = d.grid_rows, d.grid_cols
            e.grid_origin_m = tuple(d.grid_origin_m)
            e.grid_row_step_m = tuple(d.grid_row_step_m)
            e.grid_col_step_m = tuple(d.grid_col_step_m)
            if obj.get(scene_survey.GRID_KEY):  # the exact grid values the camera keeps (its float32 fields')
                e[scene_survey.GRID_KEY] = obj[scene_survey.GRID_KEY]
            own[stem] = e
            added.append(stem)
        report_lines(self, refused, "WARNING")
        if not added and not updated:
            return fail(self, InputError(f"no photo added to {obj.name}: see the messages above"))
        line = f"{obj.name}: {len(added)} photos added" + (f" ({', '.join(added)})" if added else "")
        if updated:
            line += f", the photo of {', '.join(updated)} replaced"
        self.report({"WARNING"} if refused else {"INFO"}, line)
        return {"FINISHED"}


class DOMINO_OT_remove_photo(bpy.types.Operator):
    """Remove a further photo entry from the active camera (its photo file stays)"""

    bl_idname = "domino.remove_photo"
    bl_label = "Remove Photo"
    bl_options = {"REGISTER", "UNDO"}

    entry: StringProperty(name="Photo Entry", default="", description="Name of the photo entry to remove")

    def execute(self, context):
        try:
            obj = _photo_camera(context)
        except InputError as exc:
            return fail(self, exc)
        coll = obj.domino.photo_entries
        i = coll.find(self.entry)
        if i < 0:
            return fail(self, InputError(f"{obj.name} has no further photo '{self.entry}'", path="scene"))
        coll.remove(i)
        self.report({"INFO"}, f"{obj.name}: photo entry {self.entry} removed")
        return {"FINISHED"}


classes = (
    DOMINO_OT_calibrate_cameras,
    DOMINO_OT_calibrate_survey,
    DOMINO_OT_assign_photos,
    DOMINO_OT_add_photos,
    DOMINO_OT_remove_photo,
)
