"""Find the dot grid in every photo of the selected cameras and show what was found.

A camera's photos are its own Photo and its further photos (a fixed camera's ``<camera>.sNN``, the
photos Add Photos gave it): the finder runs on each as ``calibrate`` runs it on the panel's survey
(core.calib.session.find_photo_grids), in a worker thread (progress per photo, Esc cancels). Each
photo's outcome is kept on the photo entry Calibrate reads the photo from (the camera's Grid line, or
the further photo's row in the Calibrate panel); the numbered dots of each photo go to the Output
Folder's ``grid_previews/<entry>.png`` (and ``<entry>.json``, as ``find-grid --json`` writes it), the
camera's own photo's (else its first further photo's) shown behind the camera.

**Esc.** The job writes the previews into a staging folder (``grid_previews/.find_grid_staging-<pid>``); only
the finished run moves them into place, with the outcomes onto the photo entries, at once in the main
thread. A cancelled run (Esc, or an error) leaves the scene and ``grid_previews`` as they were: no
photo gets an outcome or a preview of a run that did not end (a staging folder an Esc pressed after the
last photo left behind goes at the next run). A preview that cannot be moved into place puts back every
file the run had moved: ``grid_previews`` never mixes two runs.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
from pathlib import Path

import bpy

from ..bridge import result_scene, scene_survey
from ..commands.calibrate import MAX_MISSING
from ..core.calib.session import find_photo_grids
from ..core.errors import DominoError, InputError
from ..core.io.outputs import write_error
from ._support import OutputFolderJob, fail, output_folder, report_lines

PREVIEW_SUBFOLDER = "grid_previews"
#: Where a running Find Grid writes its previews (inside grid_previews: the same file system, os.replace).
STAGING = ".find_grid_staging"


def staging_dir(out) -> Path:
    """This Blender's staging folder in ``out`` (one per process: another Blender's run into the same
    folder keeps its own)."""
    return Path(out) / f"{STAGING}-{os.getpid()}"


def photo_holders(scene) -> dict:
    """{photo entry name: the property group holding its Photo and grid status} over the scene's photo cameras."""
    out = {}
    for obj in scene_survey.photo_cameras(scene):
        out[obj.name] = obj.domino
        for e in obj.domino.photo_entries:
            out[e.name] = e
    return out


class DOMINO_OT_find_grid(OutputFolderJob, bpy.types.Operator):
    """Find the dot grid in every photo of the selected cameras (their own and their further photos) and show
    the numbered dots behind the camera (previews go to the Output Folder's grid_previews). Esc cancels"""

    bl_idname = "domino.find_grid"
    bl_label = "Find Grid"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return any(o.type == "CAMERA" and scene_survey.has_photo(o) for o in context.selected_objects)

    def prepare(self, context):
        scene = context.scene
        try:
            out_dir = output_folder(scene, PREVIEW_SUBFOLDER)
        except DominoError as exc:
            return fail(self, exc)
        names, notes = scene_survey.selected_entry_names(context)
        survey, no_photo = scene_survey.grid_survey(scene, names)
        report_lines(self, notes)
        if not survey["cameras"]:
            return fail(self, InputError("no selected camera has a photo: set its Photo (Calibrate panel)"))
        for h in (photo_holders(scene).get(n) for n in no_photo):
            if h is not None:
                h.grid_status = ""
        return {"survey": survey, "out": out_dir, "no_photo": no_photo, "max_missing": scene.domino.max_missing_dots}

    def work(self, inputs, progress):
        """The finder on every photo, its previews into the staging folder (no bpy; ``self`` unused)."""
        staging = staging_dir(inputs["out"])
        shutil.rmtree(staging, ignore_errors=True)  # an earlier run's, left by a Blender that quit mid-run
        try:
            max_missing = inputs.get("max_missing", MAX_MISSING)  # the panel's Missing Dots
            return find_photo_grids(inputs["survey"], staging, max_missing=max_missing, progress=progress)
        except BaseException:  # Esc (JobCancelled) or an error: nothing of this run stays
            shutil.rmtree(staging, ignore_errors=True)
            raise

    def finish(self, context, inputs, value):
        try:
            value = _put_in_place(value, Path(inputs["out"]))
        except DominoError as exc:
            return fail(self, exc)
        scene = context.scene
        holders = photo_holders(scene)
        entries = scene_survey.all_photo_entries(scene)
        previews: dict[str, list] = {}  # camera object -> [(not its own photo, order, preview path)]
        missed = []
        for i, g in enumerate(value):
            h = holders.get(g.name)
            if h is None:  # the camera was deleted while the job ran
                continue
            h.grid_status = g.message
            h.grid_candidates = g.n_candidates
            if not g.found:
                missed.append(f"{g.name}: {g.message}")
            e = entries.get(g.name)
            if g.preview is not None and e is not None:
                previews.setdefault(e.object_name, []).append((not e.main, i, str(g.preview)))
        for obj_name, shots in previews.items():  # its own photo's, else its first further photo's
            obj = bpy.data.objects.get(obj_name)
            if obj is not None:
                result_scene.set_background_photo(obj, min(shots)[2], alpha=1.0)
        report_lines(self, missed, "WARNING")
        if inputs["no_photo"]:
            self.report({"INFO"}, f"no Photo set, skipped: {', '.join(inputs['no_photo'])}")
        found = sum(1 for g in value if g.found)
        self.report(
            {"INFO"} if found == len(value) else {"WARNING"},
            f"grid found in {found}/{len(value)} photos (previews in {inputs['out']})",
        )
        return {"FINISHED"}


def _put_in_place(grids, out: Path) -> list:
    """Move the staged previews of a finished run into ``out`` (replacing a previous run's), the staging folder
    removed; the outcomes with their final paths. All or nothing: the previous run's files are moved aside
    into the staging folder first, and a move that fails puts every file back where it was.

    Raises:
        OutputError: a preview cannot be moved (names the file); ``out`` is as it was.
    """
    staging = staging_dir(out)
    aside = staging / "previous"
    done: list[tuple[Path, Path, Path | None]] = []  # (staged, placed, the previous file moved aside)
    placed = []
    try:
        for g in grids:
            moved = {}
            for key in ("preview", "grid_json"):
                src = getattr(g, key)
                if src is None:
                    continue
                src, dst = Path(src), out / Path(src).name
                old = None
                try:
                    if dst.is_file():
                        aside.mkdir(exist_ok=True)
                        old = aside / dst.name
                        os.replace(dst, old)
                    os.replace(src, dst)
                except OSError as exc:
                    if old is not None and not dst.exists():
                        os.replace(old, dst)
                    raise write_error(exc, dst) from None
                done.append((src, dst, old))
                moved[key] = dst
            placed.append(dataclasses.replace(g, **moved))
    except BaseException:
        for src, dst, old in reversed(done):  # back as it was: the run's files to staging, the previous ones in
            with contextlib.suppress(OSError):
                os.replace(dst, src)
                if old is not None:
                    os.replace(old, dst)
        raise
    shutil.rmtree(staging, ignore_errors=True)
    return placed


classes = (DOMINO_OT_find_grid,)
