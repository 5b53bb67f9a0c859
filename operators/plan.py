"""Planning operators: tiles by hand, the leapfrog plan, its steps on the timeline, coverage, predicted
accuracy, the printable dot template and the site export.

Each operator reads the scene (bridge/scene_site.site_from_scene), calls core and writes the result
back through the bridge; core errors (DominoError) become one ERROR report and CANCELLED.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import bpy
import numpy as np
from bpy.app.handlers import persistent
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper

from ..bridge import scene_plan, scene_site, scene_survey, units
from ..core.errors import DominoError, InputError
from ..core.plan.layout import (
    build_lattice_map,
    snap_placement,
    tile_crosses_wall,
    tile_inside_floor,
    write_dot_template,
)
from ..core.plan.site import Floorplan, save_site
from ..core.target import TILE_KINDS, Placement, yaw_matrix
from ._support import (
    OutputFolderError,
    OutputFolderJob,
    OutputFolderMixin,
    fail,
    output_folder,
    sub_progress,
    user_path,
)

_KIND_ITEMS = tuple((k, k.replace("_", " ").title(), f"A {k.replace('_', ' ')} tile") for k in TILE_KINDS)
_FULL_KIND_ITEMS = _KIND_ITEMS[:2]


def _output_dir(scene) -> Path | None:
    """The Output Folder as an absolute path, or None when it is relative to an unsaved .blend."""
    try:
        return output_folder(scene)
    except OutputFolderError:
        return None


_NO_OUTPUT = "the Output Folder is relative to the .blend file: save the .blend or set an absolute Output Folder"
_fail = fail


def _view_layer(context):
    return getattr(context, "view_layer", None)


# ----------------------------------------------------------------------------- tiles by hand
class DOMINO_OT_add_tile(bpy.types.Operator):
    """Add a tile at the 3D cursor, snapped to the site's dot lattice so its dots continue the other tiles'"""

    bl_idname = "domino.add_tile"
    bl_label = "Add Tile"
    bl_options = {"REGISTER", "UNDO"}

    kind: EnumProperty(name="Kind", items=_KIND_ITEMS, default="dotted", description="Kind of the tile to add")

    def execute(self, context):
        scene = context.scene
        try:
            lattice = scene_site.lattice_from_scene(scene)
        except DominoError as exc:
            return _fail(self, exc)
        target = lattice.target
        L, W = target.tile_size_m(self.kind)
        cursor_m = units.bu_to_m(scene, np.array(scene.cursor.location))[:2]
        corner = cursor_m - yaw_matrix(lattice.yaw_deg) @ np.array([L / 2, W / 2])
        pid = scene_site.new_tile_id(scene)
        p = snap_placement(lattice, Placement(id=pid, kind=self.kind, corner_m=tuple(corner), yaw_deg=lattice.yaw_deg))
        try:
            obj = scene_site.add_hand_tile(scene, p, target)
        except ValueError as exc:  # e.g. dots bigger than the tile (Tiles panel sizes)
            return _fail(self, exc)
        vl = _view_layer(context)
        if vl is not None:
            vl.update()  # a new "Tiles" collection joins the view layer on update
        if vl is not None and obj.name in vl.objects:
            for o in context.selected_objects:
                o.select_set(False)
            obj.select_set(True)
            vl.objects.active = obj
        fl = scene_site.floor_object(scene)
        if fl is not None:
            walls, _ = scene_site.walls_from_scene(scene)
            if not tile_inside_floor(p, target, scene_site.floor_polygon_m(scene, fl)):
                self.report({"WARNING"}, f"{pid} lies partly outside the floor")
            elif tile_crosses_wall(p, target, walls):
                self.report({"WARNING"}, f"{pid} crosses a wall")
        self.report(
            {"INFO"},
            f"{obj.name}: {self.kind} tile, corner ({p.corner_m[0]:.3f}, {p.corner_m[1]:.3f}) m, on the dot lattice",
        )
        return {"FINISHED"}


class DOMINO_OT_snap_tiles(bpy.types.Operator):
    """Snap the selected tiles onto the site's dot lattice (move or turn tiles freely, then snap them)"""

    bl_idname = "domino.snap_tiles"
    bl_label = "Snap Tiles"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        scene = context.scene
        tiles = [o for o in context.selected_objects if o.get(scene_plan.PLACEMENT_KEY) is not None]
        if not tiles:
            self.report({"ERROR"}, "select the tile objects to snap")
            return {"CANCELLED"}
        try:
            lattice = scene_site.lattice_from_scene(scene)
        except DominoError as exc:
            return _fail(self, exc)
        ids: dict[str, int] = {}
        for o in scene_plan.tile_objects(scene):
            pid = scene_site._tile_json(o)["id"]
            ids[pid] = ids.get(pid, 0) + 1
        worst, done, renamed = 0.0, 0, []
        for o in tiles:
            pid = scene_site._tile_json(o)["id"]
            new_id = None
            if ids.get(pid, 0) > 1:  # a duplicated tile (Shift+D) gets its own id
                new_id = scene_site.new_tile_id(scene)
                ids[pid] -= 1
                ids[new_id] = 1
                renamed.append(f"{o.name} -> {new_id}")
            try:
                _, moved = scene_site.snap_tile(scene, o, lattice, new_id)
            except ValueError as exc:
                self.report({"WARNING"}, f"{o.name}: {exc}")
                continue
            worst = max(worst, moved)
            done += 1
        if renamed:
            self.report({"INFO"}, f"duplicated tiles got new ids: {', '.join(renamed)}")
        if not done:
            self.report({"ERROR"}, "no tile could be snapped: turn them by 0 or 180 deg to the lattice")
            return {"CANCELLED"}
        self.report({"INFO"}, f"snapped {done} tile(s) to the dot lattice (largest move {1000 * worst:.0f} mm)")
        return {"FINISHED"}


class DOMINO_OT_fill_region(bpy.types.Operator):
    """Fill the selected mesh region (or the whole floor) with tiles on the dot lattice"""

    bl_idname = "domino.fill_region"
    bl_label = "Fill Region"
    bl_options = {"REGISTER", "UNDO"}

    kind: EnumProperty(
        name="Kind",
        items=_FULL_KIND_ITEMS,
        default="dotted",
        description="Kind of the full tiles (leftovers get half tiles)",
    )
    fill_edges: BoolProperty(
        name="Half Tiles at the Edges", default=True, description="Fill the leftovers at the edges with half tiles"
    )

    def execute(self, context):
        scene = context.scene
        fl = scene_site.floor_object(scene)
        if fl is None:
            self.report({"ERROR"}, "no floor: import a site or mark a mesh as Floor (Site panel, Role)")
            return {"CANCELLED"}
        try:
            floor = scene_site.floor_polygon_m(scene, fl)
            walls, _ = scene_site.walls_from_scene(scene)
            lattice = scene_site.lattice_from_scene(scene)
        except DominoError as exc:
            return _fail(self, exc)
        regions = [
            o
            for o in context.selected_objects
            if o.type == "MESH"
            and o != fl
            and o.get(scene_plan.PLACEMENT_KEY) is None
            and scene_site.role(o) not in ("WALL", "FLOORPLAN")
        ]
        region, where = None, "the floor"
        if regions:
            loops = scene_site.mesh_outline_loops_m(scene, regions[0])
            if not loops:
                self.report({"ERROR"}, f"{regions[0].name} has no outline: select a mesh with a face")
                return {"CANCELLED"}
            region, where = loops[0], regions[0].name
        lmap = build_lattice_map(floor, walls, lattice)
        try:
            objs = scene_site.fill_hand_tiles(scene, lmap, region, self.kind, self.fill_edges)
        except ValueError as exc:
            return _fail(self, exc)
        kinds = {}
        for o in objs:
            k = scene_site._tile_json(o)["kind"]
            kinds[k] = kinds.get(k, 0) + 1
        what = ", ".join(f"{n} {k}" for k, n in kinds.items()) or "no tile fits"
        self.report({"INFO"}, f"filled {where}: {what}")
        return {"FINISHED"}


# ----------------------------------------------------------------------------- the leapfrog plan
class DOMINO_OT_plan_leapfrog(OutputFolderJob, bpy.types.Operator):
    """Plan the tile layout and leapfrog steps for the planned cameras: tiles of every step, each camera's
    grid and step, plan.json, the survey skeleton and crew sheets in the Output Folder. Esc cancels"""

    bl_idname = "domino.plan_leapfrog"
    bl_label = "Plan Leapfrog"
    bl_options = {"REGISTER", "UNDO"}

    order: EnumProperty(
        name="Camera Order",
        default="auto",
        description="The order the plan visits the cameras in",
        items=(
            ("auto", "Auto", "The better of the site order and the shortest walking paths"),
            ("tsp", "Shortest Path", "Shortest walking path over the cameras' grids"),
            ("site", "Site Order", "The cameras in their listed order"),
        ),
    )
    strategy: EnumProperty(
        name="Strategy",
        default="auto",
        description="How the plan covers the cameras with grids (plan --strategy)",
        items=(
            ("auto", "Auto", "Plan with shared tile blocks and camera by camera; keep the plan moving fewer tiles"),
            ("blocks", "Shared Blocks", "Cover the cameras with shared tile blocks along a cheap tour"),
            ("cameras", "Camera by Camera", "One camera after the other"),
        ),
    )
    extra_photos: BoolProperty(
        name="Extra Photos",
        default=True,
        description="A fixed camera that sees a complete grid in a further step photographs it too (<camera>.sNN, "
        "where it lowers the predicted world error); off: one photo per camera (plan --no-extra-photos)",
    )
    all_extra_photos: BoolProperty(
        name="All Extra Photos",
        default=False,
        description="Every camera fixed: an extra photo in every further step where it sees a complete grid, whether "
        "or not it lowers the predicted world error (plan --all-extra-photos; needs Extra Photos)",
    )
    close_loop: BoolProperty(
        name="Close Loop",
        default=False,
        description="After the last camera, lay the tiles on into the view of a first-step camera (fixed), which "
        "photographs them again: a few more moves, far less drift where the route returns near its start "
        "(plan --close-loop; needs Extra Photos)",
    )
    crew_sheets: BoolProperty(name="Crew Sheets", default=True, description="Write one PNG per step")
    min_quality: FloatProperty(
        name="Min Quality",
        default=0.5,
        min=0.01,
        max=1.0,
        description="A camera's own grid spans at least this fraction of its best grid's image area; higher: "
        "better calibration, more tile moves (plan --min-quality)",
    )
    share_quality: FloatProperty(
        name="Share Quality",
        default=0.05,
        min=0.01,
        max=1.0,
        description="A grid that other cameras of the step see on the same tiles may span down to this fraction "
        "of the camera's best grid; lower: fewer tile moves (plan --share-quality)",
    )
    margin_px: FloatProperty(
        name="Margin (px)",
        default=8.0,
        min=0.0,
        max=99.0,
        description="Keep grid dots this many pixels inside the image border (plan --margin-px)",
    )
    aim_tolerance_deg: FloatProperty(
        name="Aim Tolerance (deg)",
        default=0.0,
        min=0.0,
        max=10.0,
        description="Cameras may point up to this far off their planned aim (already mounted, aim estimated): "
        "every grid stays complete, no stray dot comes into view; more tile moves. 0: cameras aimed to the "
        "plan by their live view (plan --aim-tolerance-deg)",
    )
    survey_sigma_mm: FloatProperty(
        name="Survey Error (mm)",
        default=2.0,
        min=0.01,
        max=99.0,
        description="How well the crew measures a surveyed tile's corner (plan --survey-sigma-mm)",
    )

    @classmethod
    def poll(cls, context):
        if cls.job_running():
            cls.poll_message_set("a plan is being made")
            return False
        return True

    def prepare(self, context):
        scene = context.scene
        try:
            site = scene_site.site_from_scene(scene)
        except DominoError as exc:
            return _fail(self, exc)
        if not self.extra_photos and (self.all_extra_photos or self.close_loop):
            self.report({"ERROR"}, "All Extra Photos and Close Loop need Extra Photos: tick it, or untick them")
            return {"CANCELLED"}
        return {
            "site": site,
            "out": _output_dir(scene),
            "survey_tiles": scene.domino.survey_tiles,
            "resolution_m": scene.domino.coverage_resolution_m,
            "options": {
                "order": self.order,
                "strategy": self.strategy,
                "extra_photos": self.extra_photos,
                "all_extra_photos": self.all_extra_photos,
                "close_loop": self.close_loop,
                "min_quality_ratio": self.min_quality,
                "share_quality_ratio": self.share_quality,
                "margin_px": self.margin_px,
                "aim_tolerance_deg": self.aim_tolerance_deg,
            },
            "survey_sigma_m": self.survey_sigma_mm / 1000.0,
            "crew_sheets": self.crew_sheets,
        }

    def work(self, inputs, progress):
        from ..core.io.plan import plan_to_dict, survey_skeleton, write_plan_outputs
        from ..core.plan.coverage import coverage_for_site
        from ..core.plan.leapfrog import PlanOptions, plan_site

        site, out, n_survey = inputs["site"], inputs["out"], inputs["survey_tiles"]
        split = (0.25, 0.85) if n_survey else (0.8, 0.8)
        plan = plan_site(site, PlanOptions(**inputs["options"]), progress=sub_progress(progress, 0.0, split[0]))
        rec = None
        if n_survey:
            from ..core.plan.survey_points import plan_with_survey_points

            plan, rec = plan_with_survey_points(
                site,
                plan,
                n_survey,
                sigma_m=inputs["survey_sigma_m"],
                progress=sub_progress(progress, split[0], split[1]),
            )
        skeleton = survey_skeleton(site, plan)  # with the plan's predicted_world_error_mm, as `plan` writes it
        written = None
        if out is not None:
            progress(int(1000 * split[1]), 1000, "writing plan.json, survey.json and the crew sheets")
            try:
                cov = coverage_for_site(site, resolution_m=inputs["resolution_m"])
                written = write_plan_outputs(site, plan, out, crew_sheets=inputs["crew_sheets"], coverage=cov)
            except OSError as exc:
                raise DominoError(f"cannot write the plan files into {out}: {exc.strerror or exc}") from None
        progress(1000, 1000, "plan done")
        return {"plan": plan, "rec": rec, "plan_dict": plan_to_dict(plan), "skeleton": skeleton, "written": written}

    def finish(self, context, inputs, value):
        scene = context.scene
        site, out = inputs["site"], inputs["out"]
        plan, rec = value["plan"], value["rec"]
        scene_site.build_plan_tiles(scene, plan)
        scene_site.apply_plan_to_cameras(scene, plan, value["skeleton"])
        scene_site.store_plan(value["plan_dict"], value["skeleton"])
        wrote = ""
        if out is None:
            self.report({"WARNING"}, f"files not written: {_NO_OUTPUT}")
        else:
            written = value["written"] or {}
            n_sheets = sum(1 for k in written if k.startswith("crew_sheet_"))
            wrote = f"; wrote plan.json, survey.json{f', {n_sheets} crew sheets' if n_sheets else ''} to {out}"
        p = scene.domino
        n = len(plan.steps)
        p.active_step = 0
        if n and p.step_timeline:
            scene.frame_end = scene.frame_start + n - 1
            scene.frame_current = scene.frame_start
        if n:
            scene_site.show_plan_step(scene, 0, scene_site.stored_plan(), view_layer=_view_layer(context))
        for w in plan.warnings:
            self.report({"WARNING"}, w)
        for name, reason in plan.unplanned:
            self.report({"WARNING"}, f"{name} not planned: {reason}")
        survey_line = ""
        if rec is not None:
            survey_line = (
                f", survey {', '.join(rec.ids)} (predicted world error {rec.joint_dot_std_rms_mm[0]:.1f} -> "
                f"{rec.joint_dot_std_rms_mm[-1]:.1f} mm)"
            )
        line = (
            f"{len(plan.cameras)}/{len(site.cameras)} cameras planned, {n} steps, {plan.moves_total} tile moves, "
            f"{plan.carry_m_total:.1f} m carried{survey_line}"
        )
        hand = scene_survey.hand_added_entries(scene)
        if hand:  # Add Photos' photos outlive a new plan (its own further photos are replaced)
            line += f", kept {len(hand)} photos added by hand ({', '.join(hand[:6])}{' ...' if len(hand) > 6 else ''})"
        p.plan_summary = f"{len(plan.cameras)}/{len(site.cameras)} planned, {n} steps, {plan.moves_total} moves"
        p.plan_detail = line + wrote
        self.report({"WARNING"} if plan.unplanned else {"INFO"}, line + wrote)
        return {"FINISHED"}


class DOMINO_OT_show_step(bpy.types.Operator):
    """Show only the tiles of a leapfrog step, colour the tiles laid for it and select the camera(s) to shoot"""

    bl_idname = "domino.show_step"
    bl_label = "Show Step"
    bl_options = {"REGISTER", "UNDO"}

    step: IntProperty(name="Step", default=-1, min=-1, description="-1: the Tiles panel's step")
    delta: IntProperty(name="Offset", default=0, description="Show this many steps after (or before) the current")
    show_all: BoolProperty(name="All Steps", default=False, description="Show the tiles of every step")

    def execute(self, context):
        scene = context.scene
        plan = scene_site.stored_plan()
        if plan is None or not plan["steps"]:
            self.report({"ERROR"}, "no plan in this file: run Plan Leapfrog first")
            return {"CANCELLED"}
        vl = _view_layer(context)
        if self.show_all:
            info = scene_site.show_plan_step(scene, None, plan, view_layer=vl)
            self.report({"INFO"}, f"all {len(plan['steps'])} steps shown ({info['tiles']} tile placements)")
            return {"FINISHED"}
        n = len(plan["steps"])
        p = scene.domino
        k = (self.step if self.step >= 0 else p.active_step) + self.delta
        k = min(max(k, 0), n - 1)
        p.active_step = k
        if p.step_timeline:
            scene.frame_current = scene.frame_start + k  # no frame-change handler call: shown below
        info = scene_site.show_plan_step(scene, k, plan, view_layer=vl)
        todo = f"photograph {', '.join(info['cameras'])}" if info["cameras"] else "transit (no photo)"
        lay = f"lay {len(info['moved'])} ({', '.join(info['moved'])})" if info["moved"] else "lay none"
        lift = f", lift {len(info['lifted'])}" if info["lifted"] else ""
        self.report({"INFO"}, f"step {k} of {n - 1}: {info['tiles']} tiles, {lay}{lift}; {todo}")
        return {"FINISHED"}


@persistent
def _domino_frame_change(scene, *_args) -> None:
    """Timeline -> step: frame (scene start + N) shows leapfrog step N (Scene.domino.step_timeline)."""
    props = getattr(scene, "domino", None)
    if props is None or not props.step_timeline or not scene_plan.step_collections(scene):
        return
    plan = scene_site.stored_plan()
    if plan is None or not plan["steps"]:
        return
    k = min(max(scene.frame_current - scene.frame_start, 0), len(plan["steps"]) - 1)
    if props.active_step != k:
        props.active_step = k
    ctx = bpy.context
    vl = ctx.view_layer if getattr(ctx, "scene", None) == scene else None
    scene_site.show_plan_step(scene, k, plan, view_layer=vl)


# ----------------------------------------------------------------------------- coverage and accuracy
class DOMINO_OT_update_coverage(bpy.types.Operator):
    """Compute what the planned cameras see (walls occlude): footprints, pixel density in EN 62676-4 bands,
    overlap count, blind spots and warnings"""

    bl_idname = "domino.update_coverage"
    bl_label = "Update Coverage"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..core.plan.coverage import coverage_for_site

        scene = context.scene
        try:
            site = scene_site.site_from_scene(scene)
            cov = coverage_for_site(site, resolution_m=scene.domino.coverage_resolution_m)
        except DominoError as exc:
            return _fail(self, exc)
        scene_site.show_coverage(scene, cov, view_layer=_view_layer(context))
        line = scene_site.store_coverage_notes(scene, cov)
        for w in cov.warnings:
            self.report({"WARNING"}, f"{w.camera}: {w.message}")
        self.report({"INFO"}, line)
        return {"FINISHED"}


class DOMINO_OT_predict_accuracy(bpy.types.Operator):
    """Predict each planned camera's calibration accuracy from the plan alone (no photos), at the dot sigma set
    in the Cameras panel, and map the predicted floor error"""

    bl_idname = "domino.predict_accuracy"
    bl_label = "Predict Accuracy"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..core.io.survey import parse_survey
        from ..core.plan.prediction import predict_survey

        scene = context.scene
        skeleton = scene_site.read_text_json(scene_site.SURVEY_TEXT)
        if skeleton is None:
            self.report({"ERROR"}, "no plan in this file: run Plan Leapfrog first")
            return {"CANCELLED"}
        try:
            site = scene_site.site_from_scene(scene)
            by_name = {c.name: c for c in site.cameras}
            cams, missing = [], []
            for c in skeleton["cameras"]:
                sc = by_name.get(c.get("camera_id", c["name"]))  # an extra photo <camera>.sNN: its camera
                if sc is None:
                    missing.append(c["name"])
                    continue
                d = dict(
                    c,
                    position_hint_m=list(sc.position_m),
                    look_at_m=list(sc.look_at_m),
                    roll_deg=sc.roll_deg,
                    image_size_px=list(sc.image_size_wh),
                    pixel_size_mm=list(sc.pixel_size_mm),
                    focal_length_mm=sc.focal_length_mm,
                    principal_point_px=list(sc.principal_point_or_centre_px),
                )
                if sc.kappa1_per_mm2:
                    d["kappa1_per_mm2"] = sc.kappa1_per_mm2
                cams.append(d)
            if not cams:
                raise InputError(
                    "none of the plan's cameras is in the scene any more: run Plan Leapfrog again", path="scene"
                )
            survey = parse_survey(dict(skeleton, cameras=cams), check_files=False, require_photos=False)
            pred = predict_survey(survey, scene.domino.sigma_px)
        except DominoError as exc:
            return _fail(self, exc)
        for o in scene_site.planned_camera_objects(scene):
            o.domino.predicted_centre_std_mm = o.domino.predicted_single_std_mm = 0.0
            o.domino.predicted_floor_error_mm = 0.0
        stds = {}
        for c in pred.photos:
            obj = bpy.data.objects.get(c.name)
            single = float(np.linalg.norm(c.centre_std_m) * 1000.0)
            net = (
                float(np.linalg.norm(c.network_centre_std_m) * 1000.0) if c.network_centre_std_m is not None else single
            )
            stds[c.name] = net
            if obj is not None:
                obj.domino.predicted_centre_std_mm = net
                obj.domino.predicted_single_std_mm = single
                obj.domino.predicted_floor_error_mm = (
                    float(np.median(c.single_view_floor_std_mm))
                    if c.single_view_floor_std_mm is not None and len(c.single_view_floor_std_mm)
                    else 0.0
                )
        scene_site._text(scene_site.PREDICTION_TEXT, pred.to_dict())
        _, _, top = scene_site.show_prediction_map(scene, pred, site, scene.domino.coverage_resolution_m)
        for name in missing:
            self.report({"WARNING"}, f"{name} is planned but not in the scene: left out")
        worst = max(stds, key=stds.get)
        kind = "network" if pred.placements else "single view"
        line = (
            f"predicted centre std {min(stds.values()):.1f}-{stds[worst]:.1f} mm ({kind}, sigma "
            f"{scene.domino.sigma_px:g} px) for {len(stds)} cameras; least accurate {worst}; "
            f"floor map 0-{top:.1f} mm"
        )
        scene.domino.prediction_summary = (
            f"centre ± {min(stds.values()):.1f}-{stds[worst]:.1f} mm ({'network' if pred.placements else 'single'})"
        )
        scene.domino.prediction_detail = line
        self.report({"INFO"}, line)
        return {"FINISHED"}


# ----------------------------------------------------------------------------- exports
class DOMINO_OT_export_dot_template(OutputFolderMixin, bpy.types.Operator):
    """Write a printable true-scale drawing of a tile and its dots (PNG that records its dpi)"""

    bl_idname = "domino.export_dot_template"
    bl_label = "Export Dot Template"
    bl_options = {"REGISTER", "UNDO"}  # a folder chosen for an unsaved .blend becomes the scene's Output Folder

    kind: EnumProperty(name="Kind", items=_KIND_ITEMS, default="dotted", description="Tile kind to draw")
    dpi: FloatProperty(name="DPI", default=50.0, min=5.0, max=600.0, description="Print resolution (100% scale)")
    filepath: StringProperty(
        name="File",
        subtype="FILE_PATH",
        default="",
        description="PNG to write (default: dot_template_<kind>.png in the Output Folder)",
    )

    def invoke(self, context, event):
        if self.filepath:
            return self.execute(context)
        return self.ask_output_folder(context) or self.execute(context)

    def execute(self, context):
        scene = context.scene
        self.take_output_folder(context)
        try:
            if self.filepath:
                path = user_path(self.filepath)
            else:
                path = output_folder(scene) / f"dot_template_{self.kind}.png"
        except DominoError as exc:
            return _fail(self, exc)
        try:
            target = scene_site.target_from_scene(scene)
            path.parent.mkdir(parents=True, exist_ok=True)
            write_dot_template(path, target, kind=self.kind, dpi=self.dpi)
        except (DominoError, OSError, ValueError) as exc:
            return _fail(self, exc)
        L, W = (1000 * s for s in target.tile_size_m(self.kind))
        self.report(
            {"INFO"},
            f"{path}: {self.kind} tile {L:.0f} x {W:.0f} mm, {1000 * target.dot_size_m:.0f} mm "
            f"dots; print at {self.dpi:g} dpi, 100% scale",
        )
        return {"FINISHED"}


class DOMINO_OT_export_site(bpy.types.Operator, ExportHelper):
    """Export the scene's floor, walls, planned cameras, inventory and target as a site file (domino-site/1)"""

    bl_idname = "domino.export_site"
    bl_label = "Export Site"

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})

    def execute(self, context):
        if not self.filepath:
            self.report({"ERROR"}, "choose the site file to write")
            return {"CANCELLED"}
        try:
            path = str(user_path(self.filepath))
            site = scene_site.site_from_scene(context.scene)
            folder = os.path.dirname(path)
            if site.floorplan is not None:
                image = os.path.join(site.base_dir, site.floorplan.image)
                try:
                    rel = os.path.relpath(image, folder)
                except ValueError:
                    rel = image
                site = replace(
                    site,
                    floorplan=Floorplan(rel, site.floorplan.pixels_per_m, site.floorplan.origin_px),
                    base_dir=folder,
                )
            os.makedirs(folder, exist_ok=True)
            save_site(site, path)
        except (DominoError, OSError) as exc:
            return _fail(self, exc)
        self.report(
            {"INFO"},
            f"{path}: {len(site.cameras)} planned cameras, {len(site.walls_m)} walls, floor "
            f"{len(site.floor_m)} corners",
        )
        return {"FINISHED"}


classes = (
    DOMINO_OT_add_tile,
    DOMINO_OT_snap_tiles,
    DOMINO_OT_fill_region,
    DOMINO_OT_plan_leapfrog,
    DOMINO_OT_show_step,
    DOMINO_OT_update_coverage,
    DOMINO_OT_predict_accuracy,
    DOMINO_OT_export_dot_template,
    DOMINO_OT_export_site,
)


def register() -> None:
    """Add the timeline -> step handler (frame_change_post)."""
    if _domino_frame_change not in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.append(_domino_frame_change)


def unregister() -> None:
    """Remove the handler (also copies left by a reloaded module)."""
    for h in list(bpy.app.handlers.frame_change_post):
        if getattr(h, "__name__", "") == _domino_frame_change.__name__:
            bpy.app.handlers.frame_change_post.remove(h)
