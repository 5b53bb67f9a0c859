"""Scene data model: ``Scene.domino`` (DOMINO_PG_scene) and ``Object.domino`` (DOMINO_PG_object).

Everything the panels edit lives here, so saving the .blend saves the plan and the
calibration. Lengths are metres (core units); bridge/units.py converts to Blender units.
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
    ("PLANNED_CAMERA", "Planned camera", "A camera of the plan"),
    ("CALIBRATED_CAMERA", "Calibrated camera", "A camera created by calibration"),
    ("TILE", "Tile", "A domino tile placement"),
    ("FLOORPLAN", "Floorplan", "The floorplan reference"),
    ("FLOOR", "Floor", "The floor region where tiles may lie"),
    ("WALL", "Wall", "A wall that blocks views"),
)

POLARITIES = (
    ("auto", "Auto", "Detect light or dark dots"),
    ("light", "Light", "Light dots on a dark board"),
    ("dark", "Dark", "Dark dots on a light board"),
)


class DOMINO_PG_coverage_note(bpy.types.PropertyGroup):
    """A coverage warning or blind spot (Update Coverage); ``name`` is the camera ("" for a blind spot)."""

    kind: StringProperty(
        name="Kind", default="", description="near_nadir, grazing, no_floor, tiny_dots, axis_misses_floor or blind_spot"
    )
    message: StringProperty(name="Message", default="")
    area_m2: FloatProperty(name="Area (m²)", default=0.0, precision=2)
    location_m: FloatVectorProperty(name="Centre (m)", size=2, default=(0.0, 0.0), description="World XY")


class DOMINO_PG_object(bpy.types.PropertyGroup):
    """Per-object Domino Grid data (cameras, tiles)."""

    role: EnumProperty(name="Role", items=OBJECT_ROLES, default="NONE")
    # camera: sensor and image
    image_width_px: IntProperty(name="Width", description="Image width in pixels", default=0, min=0)
    image_height_px: IntProperty(name="Height", description="Image height in pixels", default=0, min=0)
    pixel_size_mm: FloatVectorProperty(
        name="Pixel size (mm)",
        size=2,
        default=(0.0, 0.0),
        min=0.0,
        precision=5,
        description="Effective pixel size dx', dy in mm",
    )
    kappa1_per_mm2: FloatProperty(
        name="kappa1 (1/mm²)", default=0.0, precision=6, description="Tsai radial distortion kappa1 in mm^-2"
    )
    focal_length_mm: FloatProperty(
        name="Nominal lens (mm)", default=0.0, min=0.0, description="Nominal focal length: prior and initial guess"
    )
    # camera: photo and grid (calibration inputs)
    photo_path: StringProperty(name="Photo", subtype="FILE_PATH", description="Photo taken by this camera")
    grid_rows: IntProperty(name="Rows", default=4, min=2)
    grid_cols: IntProperty(name="Columns", default=4, min=2)
    grid_origin_m: FloatVectorProperty(
        name="Dot (0, 0) (m)", size=2, subtype="XYZ", unit="LENGTH", description="World XY of grid dot (0, 0)"
    )
    grid_row_step_m: FloatVectorProperty(name="Row step (m)", size=2, default=(0.0, 0.382), unit="LENGTH")
    grid_col_step_m: FloatVectorProperty(name="Column step (m)", size=2, default=(0.510, 0.0), unit="LENGTH")
    step: IntProperty(name="Step", default=-1, min=-1, description="Leapfrog step of the photo (-1: none)")
    # grid finder diagnostics (read-only in the UI)
    grid_status: StringProperty(name="Grid", default="", description="What the grid finder found")
    grid_candidates: IntProperty(name="Candidates", default=0)
    # calibration results (read-only in the UI)
    calib_status: StringProperty(name="Status", default="")
    calib_rms_px: FloatProperty(name="RMS (px)", default=0.0, precision=3)
    calib_centre_std_mm: FloatProperty(name="Centre std (mm)", default=0.0, precision=1)
    calib_world_std_mm: FloatProperty(
        name="World std (mm)",
        default=0.0,
        precision=1,
        description="Predicted RMS floor error at its dots (joint solve; 0: unknown)",
    )
    # tile
    tile_kind: EnumProperty(
        name="Kind",
        items=(
            ("dotted", "Dotted", ""),
            ("blank", "Blank", ""),
            ("half_length", "Half length", ""),
            ("half_width", "Half width", ""),
        ),
        default="dotted",
    )
    placement_id: StringProperty(name="Placement", default="")
    # planned camera: predicted accuracy (Predict Accuracy; read-only in the UI)
    predicted_centre_std_mm: FloatProperty(
        name="Predicted centre std (mm)",
        default=0.0,
        precision=1,
        description="Predicted std of the camera centre (network solve when "
        "the plan has placements), norm over x, y, z",
    )
    predicted_single_std_mm: FloatProperty(
        name="Single-view centre std (mm)",
        default=0.0,
        precision=1,
        description="Predicted std of the camera centre from its own photo only",
    )
    predicted_floor_error_mm: FloatProperty(
        name="Floor error (mm)",
        default=0.0,
        precision=1,
        description="Median predicted back-projection error std on the floor",
    )


class DOMINO_PG_scene(bpy.types.PropertyGroup):
    """Scene-wide Domino Grid settings."""

    site_path: StringProperty(name="Site file", subtype="FILE_PATH", description="Site JSON (domino-site/1)")
    survey_path: StringProperty(name="Survey file", subtype="FILE_PATH", description="Survey JSON (domino-survey/1)")
    output_dir: StringProperty(name="Output folder", subtype="DIR_PATH", default="//domino_out/")
    tile_length_m: FloatProperty(name="Tile length", default=1.020, min=0.01, unit="LENGTH")
    tile_width_m: FloatProperty(name="Tile width", default=0.764, min=0.01, unit="LENGTH")
    dot_size_m: FloatProperty(name="Dot size", default=0.216, min=0.001, unit="LENGTH")
    dot_polarity: EnumProperty(name="Dots", items=POLARITIES, default="auto")
    inventory_dotted: IntProperty(name="Dotted", default=8, min=0)
    inventory_blank: IntProperty(name="Blank", default=2, min=0)
    inventory_half_length: IntProperty(name="Half length", default=1, min=0)
    inventory_half_width: IntProperty(name="Half width", default=1, min=0)
    sigma_px: FloatProperty(
        name="Dot sigma (px)",
        default=0.1,
        min=0.001,
        precision=3,
        description="Assumed dot localisation std for predictions",
    )
    active_step: IntProperty(name="Step", default=0, min=0)
    measure_distance_m: FloatProperty(
        name="Real distance",
        default=1.0,
        min=0.001,
        unit="LENGTH",
        description="True distance between the two measure points",
    )
    show_planned: BoolProperty(name="Planned cameras", default=True)
    show_calibrated: BoolProperty(name="Calibrated cameras", default=True)
    colour_by: EnumProperty(
        name="Colour by",
        default="RMS",
        items=(
            ("RMS", "Reprojection RMS", "Green: the smallest reprojection RMS, red: the largest"),
            (
                "WORLD",
                "Predicted world error",
                "Green: the smallest predicted floor error at the dots (joint solve), red: the largest",
            ),
        ),
    )
    # planning (bridge/scene_site.py, operators/plan.py)
    lattice_custom: BoolProperty(
        name="Custom lattice",
        default=False,
        description="Use the lattice origin and yaw below instead of the site's (tile corners on the floor's corner)",
    )
    lattice_origin_m: FloatVectorProperty(
        name="Dot (0, 0)", size=2, default=(0.255, 0.191), unit="LENGTH", description="World XY of lattice dot (0, 0)"
    )
    lattice_yaw_deg: FloatProperty(
        name="Lattice yaw (deg)", default=0.0, description="Direction of the tiles' length, counter-clockwise from +X"
    )
    step_timeline: BoolProperty(
        name="Steps on timeline",
        default=True,
        description="Frame N (from the scene's start frame) shows leapfrog step N",
    )
    survey_tiles: IntProperty(
        name="Survey tiles",
        default=0,
        min=0,
        max=40,
        description="Tiles Plan Leapfrog picks for the crew to measure from the walls "
        "(purple; surveyed in survey.json): they pin the tile chain's drift down. "
        "4-6 typically cut the predicted world error several times",
    )
    plan_summary: StringProperty(name="Plan", default="", description="Summary of the last plan")
    coverage_resolution_m: FloatProperty(
        name="Coverage cell",
        default=0.05,
        min=0.005,
        max=1.0,
        unit="LENGTH",
        description="Raster cell size of the coverage and error maps",
    )
    coverage_summary: StringProperty(name="Coverage", default="", description="Summary of the last coverage update")
    coverage_notes: CollectionProperty(type=DOMINO_PG_coverage_note, name="Coverage notes")
    prediction_summary: StringProperty(name="Prediction", default="", description="Summary of the last prediction")


classes = (DOMINO_PG_coverage_note, DOMINO_PG_object, DOMINO_PG_scene)


def register_properties() -> None:
    bpy.types.Scene.domino = PointerProperty(type=DOMINO_PG_scene)
    bpy.types.Object.domino = PointerProperty(type=DOMINO_PG_object)


def unregister_properties() -> None:
    del bpy.types.Object.domino
    del bpy.types.Scene.domino
