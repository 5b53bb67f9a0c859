"""The known fields of every JSON object kind Domino Grid reads: the one table the readers check.

ADDING A FIELD is one line here: put its name in the tuple of its object kind (then read it where
it is used, e.g. ``f.string("lens_model", choices=...)`` in :func:`core.io.survey._read_photo`,
and document it in docs/file_format.md; tests/core/test_reader.py checks that every name here is
documented there).

The rule (docs/file_format.md, "Unknown fields"): an object kind listed in :data:`CLOSED` refuses
a field not in its tuple (exit 2 naming the field and the closest known name: "'survyed' in
placements[3]: did you mean 'surveyed'?"); the other kinds (the top level of every file, and the
objects of files Domino Grid writes itself, the result) keep unknown fields; at the top level of
a survey or a site a near miss of a known name is reported as a warning (:data:`WARN_NEAR_MISS`). Reading a field that is not in its kind's
tuple is a programming error (:class:`core.io.reader.Fields` raises ``KeyError``), so code and
table cannot drift apart.
"""

from __future__ import annotations

KNOWN_FIELDS: dict[str, tuple[str, ...]] = {
    # ------------------------------------------------------------------ survey (domino-survey/1)
    "survey": ("format", "target", "cameras", "placements", "sigma_px", "predicted_world_error_mm"),
    "survey.target": ("tile_length_m", "tile_width_m", "dot_size_m", "dot_polarity", "dot_shape"),
    "survey.camera": (
        "name",
        "image",
        "points_px",
        "points_sigma_px",
        "points_world_m",
        "image_size_px",
        "pixel_size_mm",
        "focal_length_mm",
        "principal_point_px",
        "fit_principal_point",
        "principal_point_std_px",
        "kappa1_per_mm2",
        "step",
        "grid",
        "position_hint_m",
        "position_hint_tolerance_m",
        "leftmost_dot",
        "camera_id",
        "dot_polarity",
        "look_at_m",
        "roll_deg",
        "fixed_pose",
        "board_pose",
        "lens_model",
        "fit_sx",
    ),
    "survey.grid": ("rows", "cols", "origin_m", "row_step_m", "col_step_m"),
    "survey.placement": (
        "id",
        "kind",
        "corner_m",
        "yaw_deg",
        "steps",
        "adjoins",
        "surveyed",
        "sigma_m",
        "sigma_yaw_deg",
        "check_only",
    ),
    # ------------------------------------------------------------------ site (domino-site/1)
    "site": (
        "format",
        "floor_m",
        "walls_m",
        "wall_height_m",
        "floorplan",
        "cameras",
        "inventory",
        "target",
        "lattice",
        "name",
    ),
    "site.camera": (
        "name",
        "position_m",
        "look_at_m",
        "roll_deg",
        "image_size_px",
        "pixel_size_mm",
        "focal_length_mm",
        "principal_point_px",
        "kappa1_per_mm2",
    ),
    "site.target": ("tile_length_m", "tile_width_m", "dot_size_m", "dot_polarity", "dot_shape"),
    "site.floorplan": ("image", "pixels_per_m", "origin_px"),
    "site.lattice": ("origin_m", "yaw_deg"),
    "site.inventory": ("dotted", "blank", "half_length", "half_width"),
    # ------------------------------------------------------------------ files Domino Grid writes
    "result": ("format", "cameras", "placements", "summary", "board_poses"),
    "result.camera": (
        "name",
        "status",
        "error",
        "image_size_px",
        "f_mm",
        "principal_point_px",
        "R_cam_world",
        "t_cam_world_m",
        "kappa2_per_mm4",
        "f_px",
        "board_pose",
        "rms_weighted_px",
    ),
    "result.board_pose": ("id", "R_world_board", "t_world_board_m", "std", "gauge"),
}

#: Object kinds that refuse unknown fields (the others keep them).
CLOSED: frozenset[str] = frozenset(
    {
        "survey.target",
        "survey.camera",
        "survey.grid",
        "survey.placement",
        "site.camera",
        "site.target",
        "site.floorplan",
        "site.lattice",
        "site.inventory",
    }
)

#: Open kinds whose near misses of a known name are warned about (files people edit by hand).
WARN_NEAR_MISS: frozenset[str] = frozenset({"survey", "site"})

#: How a message names an object of each kind ("fields of a survey camera: ...").
KIND_NAMES: dict[str, str] = {
    "survey": "a survey",
    "survey.target": "a target",
    "survey.camera": "a survey camera",
    "survey.grid": "a grid",
    "survey.placement": "a placement",
    "site": "a site",
    "site.camera": "a site camera",
    "site.target": "a target",
    "site.floorplan": "a floorplan",
    "site.lattice": "a lattice",
    "site.inventory": "an inventory (tile kinds)",
    "result": "a result",
    "result.camera": "a result camera",
    "result.board_pose": "a result board pose",
}
