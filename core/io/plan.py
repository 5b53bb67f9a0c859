"""Writing plans: plan.json (``domino-plan/1``), the survey skeleton (``domino-survey/1``), crew sheets.

plan.json follows docs/file_format.md and adds (extensions): ``carry_m_total`` (metres tiles are
carried from the placement they were lifted from), ``warnings`` (sentences), ``lattice``
(``origin_m`` of dot (0, 0), ``yaw_deg``, pitches), per-step ``lifted`` (placements taken up for the
step) and ``photos`` (``{"photo", "camera"}`` of every photo taken in the step: a camera's main
photo has the camera's name, an extra photo ``<camera>.sNN``), ``cameras`` (a summary per planned
photo: camera, step, rows, cols, dots, image spread), ``predicted_world_error_mm`` and ``stats``.

The survey skeleton lists the planned photos (sensor fields from the site, ``step``, ``grid``,
``position_hint_m``, and the planned aim ``look_at_m`` / ``roll_deg`` that ``predict`` uses; no
``image`` yet; a camera with extra photos gets ``camera_id`` and ``fixed_pose: true`` on each of its
photos, a camera closing a loop (plan stats ``loop_cameras``) ``fit_principal_point: true``), every placement (``kind``, ``corner_m``, ``yaw_deg``, ``steps``, ``adjoins``, ``surveyed``
false, ``sigma_m`` 0.0012, ``sigma_yaw_deg`` 0.05) and the top-level ``predicted_world_error_mm``.
:func:`survey_skeleton_from_dict` reads it back (round trip used by the tests).

Crew sheets are drawn by :mod:`core.report.crew_sheets` (:func:`render_crew_sheet`, re-exported here).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from ..plan.leapfrog import Plan
from ..plan.site import Site, write_json_atomic
from ..report.crew_sheets import _NEW_BGR, render_crew_sheet
from ..target import DominoTarget, GridSpec, Placement
from .survey import SURVEY_FORMAT

if TYPE_CHECKING:
    from ..hints import PathLike
    from ..plan.coverage import CoverageResult

__all__ = ["_NEW_BGR", "render_crew_sheet"]

PLAN_FORMAT = "domino-plan/1"
#: Longest side of a coverage map, pixels.
MAP_MAX_PX = 4000


def _r(x, nd=4):
    return [round(float(v), nd) for v in x]


def plan_to_dict(plan: Plan) -> dict:
    """plan.json content (docs/file_format.md ``domino-plan/1`` plus the extensions listed in the module docstring)."""
    steps = []
    for k, st in enumerate(plan.steps):
        prev = set(plan.steps[k - 1].placements) if k else set()
        lifted = sorted(prev - set(st.placements), key=lambda s: int(s[1:]))
        steps.append(
            {
                "step": st.step,
                "placements": list(st.placements),
                "moves": [{"placement": p, "from": f} for p, f in st.moves],
                "cameras": list(st.cameras),
                "photos": [{"photo": c.name, "camera": c.camera_name} for c in plan.step_photos(k)],
                "lifted": lifted,
            }
        )
    t = plan.target
    out = {
        "format": PLAN_FORMAT,
        "steps": steps,
        "unplanned": [{"name": n, "reason": r} for n, r in plan.unplanned],
        "moves_total": int(plan.moves_total),
        "carry_m_total": float(plan.carry_m_total),
        "cameras": [
            {
                "name": c.name,
                "camera": c.camera_name,
                "step": c.step,
                "rows": c.grid.rows,
                "cols": c.grid.cols,
                "n_dots": c.n_dots,
                "image_spread": round(c.quality, 4),
            }
            for c in plan.photos
        ],
        "lattice": {
            "origin_m": _r(plan.lattice.origin_m),
            "yaw_deg": plan.lattice.yaw_deg,
            "pitch_m": [t.pitch_length_m, t.pitch_width_m],
        },
        "warnings": list(plan.warnings),
        "stats": dict(plan.stats),
    }
    if plan.joint_dot_std_rms_mm is not None:
        out["predicted_world_error_mm"] = round(float(plan.joint_dot_std_rms_mm), 3)
    return out


def survey_skeleton(site: Site, plan: Plan) -> dict:
    """survey.json content (docs/file_format.md ``domino-survey/1``) for the planned photos, without images.

    Every planned photo is one entry: a camera's main photo under its name, its extra photos as
    ``<camera>.sNN``; the photos of a camera with extra photos all carry ``camera_id`` (the camera's
    name) and ``fixed_pose: true``; those of a camera whose revisit photo closes a loop (the plan's
    ``stats["loop_cameras"]``) ``fit_principal_point: true`` (the loop pays only with it fitted,
    docs/benchmarks/sample_site.md). The plan's predicted world error is the top-level
    ``predicted_world_error_mm`` when it was computed.
    """
    t = site.target
    fixed = {c.camera_name for c in plan.extra_photos}
    loop = set(plan.stats.get("loop_cameras") or ())
    cams = []
    for c in plan.photos:
        sc = site.camera(c.camera_name)
        d = {
            "name": c.name,
            "image_size_px": list(sc.image_size_wh),
            "pixel_size_mm": list(sc.pixel_size_mm),
            "focal_length_mm": sc.focal_length_mm,
            "principal_point_px": list(sc.principal_point_or_centre_px),
            "step": c.step,
            "grid": {
                "rows": c.grid.rows,
                "cols": c.grid.cols,
                "origin_m": _r(c.grid.origin_m, 6),
                "row_step_m": _r(c.grid.row_step_m, 6),
                "col_step_m": _r(c.grid.col_step_m, 6),
            },
            "position_hint_m": _r(c.position_hint_m, 4),
            "look_at_m": _r(sc.look_at_m, 4),
            "roll_deg": sc.roll_deg,
        }  # the planned aim, for `predict`
        if sc.kappa1_per_mm2:  # the site's lens: the solve's start and `predict`'s model
            d["kappa1_per_mm2"] = sc.kappa1_per_mm2
        if c.camera_name in fixed:
            d["camera_id"] = c.camera_name
            d["fixed_pose"] = True
        if c.camera_name in loop:  # a loop closed by one camera's photos pays only with its principal point fitted
            d["fit_principal_point"] = True
        cams.append(d)
    pls = [
        {
            "id": p.id,
            "kind": p.kind,
            "corner_m": _r(p.corner_m, 6),
            "yaw_deg": p.yaw_deg,
            "steps": list(p.steps),
            "adjoins": list(p.adjoins),
            "surveyed": bool(p.surveyed),
            "sigma_m": 0.0012 if p.sigma_m is None else p.sigma_m,
            "sigma_yaw_deg": 0.05 if p.sigma_yaw_deg is None else p.sigma_yaw_deg,
            **({"check_only": True} if p.check_only else {}),
        }
        for p in plan.placements
    ]
    out: dict[str, Any] = {
        "format": SURVEY_FORMAT,
        "target": {
            "tile_length_m": t.tile_length_m,
            "tile_width_m": t.tile_width_m,
            "dot_size_m": t.dot_size_m,
            "dot_polarity": t.dot_polarity,
            **({"dot_shape": t.dot_shape} if t.dot_shape != "square" else {}),
        },
        "cameras": cams,
        "placements": pls,
    }
    if plan.joint_dot_std_rms_mm is not None:
        out["predicted_world_error_mm"] = round(float(plan.joint_dot_std_rms_mm), 3)
    return out


def survey_skeleton_from_dict(d: dict) -> tuple[DominoTarget, list[tuple[str, int, GridSpec]], list[Placement]]:
    """Read a survey skeleton back: (target, [(camera, step, grid)], placements)."""
    t = d["target"]
    target = DominoTarget(t["tile_length_m"], t["tile_width_m"], t["dot_size_m"], t.get("dot_polarity", "light"))
    cams = [(c["name"], int(c["step"]), GridSpec(**c["grid"])) for c in d["cameras"]]
    pls = [
        Placement(
            id=p["id"],
            kind=p["kind"],
            corner_m=p["corner_m"],
            yaw_deg=p["yaw_deg"],
            steps=p["steps"],
            adjoins=p["adjoins"],
            surveyed=p["surveyed"],
            sigma_m=p["sigma_m"],
            sigma_yaw_deg=p["sigma_yaw_deg"],
        )
        for p in d["placements"]
    ]
    return target, cams, pls


def write_plan_outputs(
    site: Site,
    plan: Plan,
    out_dir: PathLike,
    *,
    crew_sheets: bool = True,
    coverage: CoverageResult | None = None,
    coverage_maps: bool = True,
) -> dict:
    """Write plan.json, survey.json, crew sheets and coverage maps into ``out_dir``.

    Args:
        site: the site.
        plan: its plan.
        out_dir: output folder (created).
        crew_sheets: write ``crew_sheets/step_NNN.png`` and ``crew_sheets.html`` (every step one printed page).
        coverage: a :class:`core.plan.coverage.CoverageResult` of the site's cameras (computed when
            None and maps or sheets are asked for).
        coverage_maps: write ``coverage_density.png`` and ``coverage_overlap.png``.

    Returns:
        Name -> path of every file written.
    """
    from ..plan.coverage import coverage_figure, coverage_for_site
    from .images import write_png

    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    written = {}
    if (crew_sheets or coverage_maps) and coverage is None:
        coverage = coverage_for_site(site)
    pd = plan_to_dict(plan)
    if coverage is not None:
        pd["coverage"] = coverage.summary()
    written["plan"] = write_json_atomic(os.path.join(out_dir, "plan.json"), pd)
    written["survey"] = write_json_atomic(os.path.join(out_dir, "survey.json"), survey_skeleton(site, plan))
    if coverage_maps and coverage is not None:
        cams = {c.name: c.to_camera() for c in site.cameras}
        # at most MAP_MAX_PX on the long side: a 1 km floor at 50 px/m would be a 50,000 px image
        r = coverage.raster
        ppm = min(50.0, MAP_MAX_PX / max(r.shape[0] * r.resolution_m, r.shape[1] * r.resolution_m, 1e-9))
        for kind in ("density", "overlap"):
            path = os.path.join(out_dir, f"coverage_{kind}.png")
            write_png(path, coverage_figure(coverage, kind, walls_m=site.walls_m, cameras=cams, px_per_m=ppm))
            written[f"coverage_{kind}"] = path
    if crew_sheets:
        folder = os.path.join(out_dir, "crew_sheets")
        os.makedirs(folder, exist_ok=True)
        fps = {c.name: list(c.footprints_m) for c in coverage.cameras} if coverage is not None else {}
        for k in range(len(plan.steps)):
            path = os.path.join(folder, f"step_{k:03d}.png")
            write_png(path, render_crew_sheet(site, plan, k, fps))
            written[f"crew_sheet_{k}"] = path
        from ..report.crew_sheets import crew_sheets_html
        from .survey import atomic_write_text

        written["crew_sheets_html"] = os.fspath(
            atomic_write_text(os.path.join(out_dir, "crew_sheets.html"), crew_sheets_html(site, plan, fps))
        )
    return written
