"""Scene data model: ``Scene.domino`` (DOMINO_PG_scene) and ``Object.domino`` (DOMINO_PG_object).

Everything the panels edit lives here, so saving the .blend saves the plan and the
calibration. Lengths are metres (core units); bridge/units.py converts to Blender units.
Labels are Title Case as Blender's own; every property has a tooltip (``description``).
Property identifiers never change (old .blend files keep their values); what a value means is
converted on load where it changed (registration.py's load handler, bridge/result_scene.py).
"""

from __future__ import annotations

import bpy
from bpy.props import (
    BoolProperty,
    CollectionProperty,
    EnumProperty,
    FloatProperty,
    FloatVectorProperty,
    IntProperty,
    PointerProperty,
    StringProperty,
)

OBJECT_ROLES = (
    ("NONE", "None", "Not a Domino Grid object"),
    ("PLANNED_CAMERA", "Planned Camera", "A camera of the plan: its photo calibrates it"),
    ("CALIBRATED_CAMERA", "Calibrated Camera", "A camera created by a calibration (never read back as a photo)"),
    ("TILE", "Tile", "A domino tile placement"),
    ("FLOORPLAN", "Floorplan", "The floorplan reference image"),
    ("FLOOR", "Floor", "The floor region where tiles may lie"),
    ("WALL", "Wall", "A wall that blocks views and tiles"),
)

#: String properties holding paths the user may give relative to the .blend ("//"): Blender 4.5+ asks for the
#: option (it warns on "//" otherwise); 4.2 does not know it.
_RELATIVE_PATH = {"PATH_SUPPORTS_BLEND_RELATIVE"} if bpy.app.version >= (4, 5, 0) else set()

POLARITIES = (
    ("auto", "Auto", "Detect light or dark dots"),
    ("light", "Light", "Light dots on a dark board"),
    ("dark", "Dark", "Dark dots on a light board"),
)


def _select_camera(self, context) -> None:
    """Camera list click: make the camera the active, selected object."""
    objs = context.scene.objects
    if not 0 <= self.camera_index < len(objs):
        return
    obj = objs[self.camera_index]
    vl = context.view_layer
    if vl is None or obj.name not in vl.objects:
        return
    for o in context.selected_objects:
        o.select_set(False)
    try:
        obj.select_set(True)
    except RuntimeError:  # hidden
        pass
    vl.objects.active = obj


def _show_note(self, context) -> None:
    """Coverage list click: select the camera the note is about, or put the 3D cursor on the blind spot."""
    notes = self.coverage_notes
    if not 0 <= self.coverage_note_index < len(notes):
        return
    note = notes[self.coverage_note_index]
    if note.name:
        objs = context.scene.objects
        for i, o in enumerate(objs):
            if o.name == note.name:
                self.camera_index = i  # selects it (_select_camera)
                return
    else:
        from .bridge import units

        x, y = units.m_to_bu(context.scene, note.location_m)
        context.scene.cursor.location = (float(x), float(y), 0.0)


class DOMINO_PG_coverage_note(bpy.types.PropertyGroup):
    """A coverage warning or blind spot (Update Coverage); ``name`` is the camera ("" for a blind spot)."""

    kind: StringProperty(
        name="Kind",
        default="",
        description="What the note is about: near_nadir, grazing, no_floor, tiny_dots, axis_misses_floor or blind_spot",
    )
    message: StringProperty(name="Message", default="", description="The warning, as Update Coverage reported it")
    area_m2: FloatProperty(name="Area (m²)", default=0.0, precision=2, description="Area of the blind spot")
    location_m: FloatVectorProperty(
        name="Centre (m)", size=2, default=(0.0, 0.0), description="World XY of the blind spot's centre"
    )


class DOMINO_PG_photo_entry(bpy.types.PropertyGroup):
    """A further photo of a fixed camera (plan entry ``<camera>.sNN``): its own step, grid and photo file.

    ``name`` is the photo entry's name as in survey.json (``cam03.s05``); the camera's first photo
    is the camera object's own Photo, Step and grid fields.
    """

    photo_path: StringProperty(
        name="Photo",
        subtype="FILE_PATH",
        options=_RELATIVE_PATH,
        description="Photo this camera took in the entry's step",
    )
    step: IntProperty(name="Step", default=-1, min=-1, description="Leapfrog step of this photo (-1: none)")
    grid_rows: IntProperty(name="Rows", default=4, min=2, description="Dot rows of the grid in this photo")
    grid_cols: IntProperty(name="Columns", default=4, min=2, description="Dot columns of the grid in this photo")
    grid_origin_m: FloatVectorProperty(
        name="Dot (0, 0)", size=2, unit="LENGTH", description="World XY of the grid's dot (0, 0)"
    )
    grid_row_step_m: FloatVectorProperty(
        name="Row Step", size=2, default=(0.0, 0.382), unit="LENGTH", description="World XY from dot (r, c) to (r+1, c)"
    )
    grid_col_step_m: FloatVectorProperty(
        name="Column Step",
        size=2,
        default=(0.510, 0.0),
        unit="LENGTH",
        description="World XY from dot (r, c) to (r, c+1)",
    )
    board_pose: StringProperty(
        name="Board Pose",
        default="",
        description="Hand-held board: the id of where the board lay for this photo (the same id on every photo "
        "taken while it lay there, e.g. pair01); the grid is then in the board's own plane and needs no Step. "
        "Empty: the grid lies on the floor",
    )
    planned: BoolProperty(
        name="Planned",
        default=False,
        description="A photo Plan Leapfrog planned (replaced when the plan is made again); off: added by hand "
        "(Add Photos), kept when the plan is made again",
    )
    # grid finder diagnostics (read-only in the UI)
    grid_status: StringProperty(name="Grid", default="", description="What the grid finder found in this photo")
    grid_candidates: IntProperty(
        name="Candidates", default=0, description="Dot candidates the grid finder saw in this photo"
    )


class DOMINO_PG_object(bpy.types.PropertyGroup):
    """Per-object Domino Grid data (cameras, tiles)."""

    role: EnumProperty(
        name="Role", items=OBJECT_ROLES, default="NONE", description="What this object is to Domino Grid"
    )
    # camera: sensor and image
    image_width_px: IntProperty(name="Width", description="Image width in pixels", default=0, min=0)
    image_height_px: IntProperty(name="Height", description="Image height in pixels", default=0, min=0)
    pixel_size_mm: FloatVectorProperty(
        name="Pixel Size (mm)",
        size=2,
        default=(0.0, 0.0),
        min=0.0,
        precision=5,
        description="Effective pixel size dx', dy in millimetres (Tsai; frame-grabber scaling included)",
    )
    kappa1_per_mm2: FloatProperty(
        name="Kappa1 (1/mm²)",
        default=0.0,
        precision=6,
        description="Tsai's radial distortion kappa1 in mm^-2 on the sensor plane",
    )
    focal_length_mm: FloatProperty(
        name="Nominal Lens (mm)",
        default=0.0,
        min=0.0,
        description="Nominal focal length: the calibration's initial guess (0: the Blender lens)",
    )
    # camera: photo and grid (calibration inputs)
    photo_path: StringProperty(
        name="Photo",
        subtype="FILE_PATH",
        options=_RELATIVE_PATH,
        description="Photo taken by this camera in its step (Assign Photos sets it from a folder)",
    )
    grid_rows: IntProperty(name="Rows", default=4, min=2, description="Dot rows of the grid in the photo")
    grid_cols: IntProperty(name="Columns", default=4, min=2, description="Dot columns of the grid in the photo")
    grid_origin_m: FloatVectorProperty(
        name="Dot (0, 0)", size=2, subtype="XYZ", unit="LENGTH", description="World XY of grid dot (0, 0)"
    )
    grid_row_step_m: FloatVectorProperty(
        name="Row Step",
        size=2,
        default=(0.0, 0.382),
        unit="LENGTH",
        description="World XY displacement from dot (r, c) to (r+1, c)",
    )
    grid_col_step_m: FloatVectorProperty(
        name="Column Step",
        size=2,
        default=(0.510, 0.0),
        unit="LENGTH",
        description="World XY displacement from dot (r, c) to (r, c+1)",
    )
    step: IntProperty(
        name="Step",
        default=-1,
        min=-1,
        description="Leapfrog step in which the photo was taken (-1: none; Plan Leapfrog sets it)",
    )
    photo_entries: CollectionProperty(
        type=DOMINO_PG_photo_entry,
        name="Further Photos",
        description="Further photos of this camera: a fixed camera's in further steps (plan entries <camera>.sNN), or photos of a hand-held board (Add Photos)",
    )
    board_pose: StringProperty(
        name="Board Pose",
        default="",
        description="Hand-held board: the id of where the board lay for this photo (the same id on every photo "
        "taken while it lay there, e.g. pair01); the grid is then in the board's own plane and needs no Step. "
        "Empty: the grid lies on the floor",
    )
    fixed_mount: BoolProperty(
        name="Fixed Mount",
        default=False,
        description="The camera did not move between its photos (on a wall, one camera of a stereo rig): they "
        "share one pose. Off: photos of one camera moved by hand share its lens only. A plan's fixed camera "
        "stays fixed",
    )
    lens_model: EnumProperty(
        name="Lens Model",
        default="KAPPA1",
        description="The lens distortion the calibration fits (the same on every photo of the camera)",
        items=(
            ("KAPPA1", "One Radial Term", "Tsai's kappa1: most lenses"),
            ("KAPPA1_KAPPA2", "Two Radial Terms", "kappa1 and kappa2, for a lens one term cannot follow"),
        ),
    )
    pixel_aspect: EnumProperty(
        name="Pixel Aspect",
        default="AUTO",
        description="Whether the calibration fits the pixels' aspect (Tsai's sx = fx / fy; the survey's fit_sx)",
        items=(
            ("AUTO", "Auto", "Fitted where the camera's photos see the target from two or more poses, else square"),
            ("FIT", "Fit", "Always fitted (needs photos of the camera from two or more poses)"),
            ("SQUARE", "Square", "Held square (sx = 1)"),
        ),
    )
    # grid finder diagnostics (read-only in the UI)
    grid_status: StringProperty(name="Grid", default="", description="What the grid finder found in the photo")
    grid_candidates: IntProperty(
        name="Candidates", default=0, description="Dot candidates the grid finder saw in the photo"
    )
    # calibration results (read-only in the UI)
    calib_status: StringProperty(name="Status", default="", description="Calibration status: ok or failed")
    calib_rms_px: FloatProperty(
        name="RMS (px)", default=0.0, precision=3, description="Reprojection RMS of the dots (0: unknown)"
    )
    calib_centre_std_mm: FloatProperty(
        name="Centre Std (mm)",
        default=0.0,
        precision=1,
        description="Std of the camera centre: the length of its x, y, z std (as Predict Accuracy gives it; "
        "0: unknown)",
    )
    calib_world_std_mm: FloatProperty(
        name="World Std (mm)",
        default=0.0,
        precision=1,
        description="Predicted RMS floor error at its dots (joint solve; 0: unknown)",
    )
    calib_solver: StringProperty(
        name="Solver",
        default="",
        description="How the camera was solved: joint (with the tile placements), per-camera (its grid taken "
        "as exact) or imported",
    )
    # tile
    tile_kind: EnumProperty(
        name="Kind",
        items=(
            ("dotted", "Dotted", "A full tile with 2 x 2 dots"),
            ("blank", "Blank", "A full tile without dots"),
            ("half_length", "Half Length", "A tile of half the length, no dots"),
            ("half_width", "Half Width", "A tile of half the width, no dots"),
        ),
        default="dotted",
        description="Tile kind",
    )
    placement_id: StringProperty(name="Placement", default="", description="Id of the tile's placement")
    check_tile: BoolProperty(
        name="Check Tile",
        default=False,
        description="The crew measured this tile to check the calibration (move its object to the measured pose): "
        "held out of the solve, the result's error at it is the independent figure (check_only in survey.json)",
    )
    # planned camera: predicted accuracy (Predict Accuracy; read-only in the UI)
    predicted_centre_std_mm: FloatProperty(
        name="Predicted Centre Std (mm)",
        default=0.0,
        precision=1,
        description="Predicted std of the camera centre (network solve when "
        "the plan has placements), length of its x, y, z std",
    )
    predicted_single_std_mm: FloatProperty(
        name="Single-View Centre Std (mm)",
        default=0.0,
        precision=1,
        description="Predicted std of the camera centre from its own photo only",
    )
    predicted_floor_error_mm: FloatProperty(
        name="Floor Error (mm)",
        default=0.0,
        precision=1,
        description="Median predicted back-projection error std on the floor",
    )


class DOMINO_PG_scene(bpy.types.PropertyGroup):
    """Scene-wide Domino Grid settings."""

    site_path: StringProperty(
        name="Site File",
        subtype="FILE_PATH",
        options=_RELATIVE_PATH,
        description="Site JSON (domino-site/1) Import Site reads",
    )
    survey_path: StringProperty(
        name="Survey File",
        subtype="FILE_PATH",
        options=_RELATIVE_PATH,
        description="Survey JSON (domino-survey/1) Calibrate Survey File reads, e.g. the plan's survey.json; "
        "photos it does not name come from the scene's cameras",
    )
    output_dir: StringProperty(
        name="Output Folder",
        subtype="DIR_PATH",
        options=_RELATIVE_PATH,
        default="//domino_out/",
        description="Where plans, grid previews and calibrations are written ('//' is the .blend's folder; "
        "an unsaved .blend asks for a folder). The calibration goes to its 'calibration' subfolder",
    )
    tile_length_m: FloatProperty(
        name="Tile Length", default=1.020, min=0.01, unit="LENGTH", description="Length of a full tile"
    )
    tile_width_m: FloatProperty(
        name="Tile Width", default=0.764, min=0.01, unit="LENGTH", description="Width of a full tile"
    )
    dot_size_m: FloatProperty(
        name="Dot Size",
        default=0.216,
        min=0.001,
        unit="LENGTH",
        description="Side of a square dot (diameter of a round one)",
    )
    dot_shape: EnumProperty(
        name="Dot Shape",
        default="square",
        description="The dots' shape, the grid finder's dot model",
        items=(
            ("square", "Square", "Square dots, the domino tile's: Dot Size is their side"),
            ("round", "Round", "Round dots (a printed sheet of discs): Dot Size is their diameter"),
        ),
    )
    dot_polarity: EnumProperty(
        name="Dots", items=POLARITIES, default="auto", description="Dot colour the grid finder looks for"
    )
    # commands/calibrate.py MAX_MISSING / MAX_MISSING_LIMIT (tests/blender/test_grid_ops.py checks they agree)
    max_missing_dots: IntProperty(
        name="Missing Dots",
        default=2,
        min=0,
        max=4,
        description="A photo's grid may lack up to this many dots (cut by the frame, hidden by a foot): Find Grid "
        "and Calibrate solve its camera from the others and name the missing dots; 0 refuses such a photo "
        "(calibrate --max-missing)",
    )
    # the calibration's solve (calibrate --per-camera, --sigma-px, --tolerance-mm; calibrate --from-blend
    # takes them from the .blend unless the command line gives them)
    joint_solve: BoolProperty(
        name="Joint Solve",
        default=True,
        description="Solve the cameras and the tile placements together in one world frame (off: each camera "
        "alone, relative to its own grid, calibrate --per-camera)",
    )
    calib_sigma_px: FloatProperty(
        name="Dot Std (px)",
        default=0.0,
        min=0.0,
        max=100.0,
        precision=3,
        step=1,
        description="The dots' localisation std the calibration's uncertainties are computed from; 0: estimated "
        "from the residuals (calibrate --sigma-px)",
    )
    tolerance_mm: FloatProperty(
        name="Tolerance (mm)",
        default=0.0,
        min=0.0,
        max=1e6,
        precision=1,
        description="Floor accuracy (RMS, mm) the verdict PASS / CHECK / FAIL is decided against; 0: 1.5x the "
        "plan's predicted world error, else 5 mm (calibrate --tolerance-mm)",
    )
    inventory_dotted: IntProperty(name="Dotted", default=8, min=0, description="Dotted tiles the crew has")
    inventory_blank: IntProperty(name="Blank", default=2, min=0, description="Blank (dotless) tiles the crew has")
    inventory_half_length: IntProperty(
        name="Half Length", default=1, min=0, description="Half-length blank tiles the crew has"
    )
    inventory_half_width: IntProperty(
        name="Half Width", default=1, min=0, description="Half-width blank tiles the crew has"
    )
    sigma_px: FloatProperty(
        name="Dot Sigma (px)",
        default=0.1,
        min=0.001,
        precision=3,
        description="Assumed dot localisation std for predictions",
    )
    active_step: IntProperty(name="Step", default=0, min=0, description="The leapfrog step shown")
    measure_distance_m: FloatProperty(
        name="Real Distance",
        default=1.0,
        min=0.001,
        unit="LENGTH",
        description="True distance between the two measure points",
    )
    show_planned: BoolProperty(
        name="Planned Cameras", default=True, description="Show planned cameras (Update Camera Display)"
    )
    show_calibrated: BoolProperty(
        name="Calibrated Cameras", default=True, description="Show calibrated cameras (Update Camera Display)"
    )
    colour_by: EnumProperty(
        name="Colour By",
        default="RMS",
        description="What colours the calibrated cameras (Update Camera Display)",
        items=(
            ("RMS", "Reprojection RMS", "Green: the smallest reprojection RMS, red: the largest"),
            (
                "WORLD",
                "Predicted World Error",
                "Green: the smallest predicted floor error at the dots (joint solve), red: the largest",
            ),
        ),
    )
    # planning (bridge/scene_site.py, operators/plan.py)
    lattice_custom: BoolProperty(
        name="Custom Lattice",
        default=False,
        description="Use the lattice origin and yaw below instead of the site's (tile corners on the floor's corner)",
    )
    lattice_origin_m: FloatVectorProperty(
        name="Dot (0, 0)", size=2, default=(0.255, 0.191), unit="LENGTH", description="World XY of lattice dot (0, 0)"
    )
    lattice_yaw_deg: FloatProperty(
        name="Lattice Yaw (°)",
        default=0.0,
        description="Direction of the tiles' length, degrees counter-clockwise from +X",
    )
    step_timeline: BoolProperty(
        name="Steps on Timeline",
        default=True,
        description="Frame N (from the scene's start frame) shows leapfrog step N",
    )
    survey_tiles: IntProperty(
        name="Survey Tiles",
        default=0,
        min=0,
        max=40,
        description="Tiles Plan Leapfrog picks for the crew to measure from the walls "
        "(purple; surveyed in survey.json): they pin the tile chain's drift down. "
        "4-6 typically cut the predicted world error several times",
    )
    plan_summary: StringProperty(name="Plan", default="", description="Short summary of the last plan")
    plan_detail: StringProperty(name="Plan Detail", default="", description="Full summary of the last plan")
    coverage_resolution_m: FloatProperty(
        name="Coverage Cell",
        default=0.05,
        min=0.005,
        max=1.0,
        unit="LENGTH",
        description="Raster cell size of the coverage and error maps",
    )
    coverage_summary: StringProperty(
        name="Coverage", default="", description="Short summary of the last coverage update"
    )
    coverage_detail: StringProperty(
        name="Coverage Detail", default="", description="Full summary of the last coverage update"
    )
    coverage_notes: CollectionProperty(
        type=DOMINO_PG_coverage_note,
        name="Coverage Notes",
        description="Warnings and blind spots of the last coverage update",
    )
    coverage_note_index: IntProperty(
        name="Coverage Note",
        default=0,
        min=0,
        update=_show_note,
        description="Click a note: select its camera, or put the 3D cursor on the blind spot",
    )
    prediction_summary: StringProperty(
        name="Prediction", default="", description="Short summary of the last prediction"
    )
    prediction_detail: StringProperty(
        name="Prediction Detail", default="", description="Full summary of the last prediction"
    )
    camera_index: IntProperty(
        name="Camera",
        default=0,
        min=0,
        update=_select_camera,
        description="Click a camera: make it the active object",
    )
    # calibration (operators/calibrate.py)
    principal_point: EnumProperty(
        name="Principal Point",
        default="AUTO",
        description="Whether the calibration estimates each lens's principal point (Auto keeps a survey's own "
        "per-camera choice, e.g. the plan's loop camera's; Fit and Fixed override it and say so)",
        items=(
            (
                "AUTO",
                "Auto",
                "As the survey says for a camera whose entry says so (the plan fits it on a camera closing a loop); "
                "else fit it in the joint solve, under its prior at the nominal value (real lenses sit a few pixels "
                "off centre: fitting keeps the centre std honest), and hold it when each camera is solved alone",
            ),
            (
                "FIT",
                "Fit",
                "Always estimate it, for every camera (a camera solved alone has no prior: needs strongly tilted "
                "views)",
            ),
            (
                "FIXED",
                "Fixed",
                "Hold it at the nominal value (the image centre, or the Blender lens shift) for every camera, the "
                "plan's loop camera too",
            ),
        ),
    )
    calibration_summary: StringProperty(
        name="Calibration", default="", description="Short summary of the last calibration"
    )
    calibration_detail: StringProperty(
        name="Calibration Detail", default="", description="Full summary of the last calibration"
    )


classes = (DOMINO_PG_coverage_note, DOMINO_PG_photo_entry, DOMINO_PG_object, DOMINO_PG_scene)


def register_properties() -> None:
    bpy.types.Scene.domino = PointerProperty(type=DOMINO_PG_scene)
    bpy.types.Object.domino = PointerProperty(type=DOMINO_PG_object)


def unregister_properties() -> None:
    del bpy.types.Object.domino
    del bpy.types.Scene.domino
