"""The calibration report: one HTML page with PNG figures, readable without knowing the code.

:func:`write_report` writes ``OUT/report.html`` and its figures in ``OUT/report_files/`` (relative
links, so the folder can be moved or zipped). Every file is written atomically. Figures are
drawn with OpenCV and numpy only. Sections, in order:

1. Summary: cameras solved / failed, overall RMS reprojection error, solver, run time and, when
   ground truth is given, the world error.
2. Cameras: per camera f (mm), kappa1 (mm^-2), principal point (px), centre (m) with their
   a-posteriori standard deviations, RMS and max residual (px), number of dots.
3. What failed and why: the error sentence of every failed camera (it says what to change).
4. Residuals: per camera, every dot at its image position with its residual (observed minus
   predicted) magnified into a vector (Pedersini, Sarti & Tubaro 1999, Fig. 6). Random arrows
   mean noise; arrows that turn together mean a model error (wrong kappa1, moved tile, ...).
5. Floor map: all dots back-projected through their camera onto the floor z = 0
   (:meth:`TsaiCamera.backproject_to_plane`), coloured by camera, with camera centres, viewing
   directions, image footprints, a metre grid and a scale bar (Olsen & Hoover 2001, Fig. 12);
   the site's floor and walls when given.
6. Tile placements: the joint solve's per-placement corrections (mm) and loop closure, when given.
7. Predicted vs achieved accuracy: with ground truth, each camera's centre error against its
   predicted standard deviation and the world back-projection error; with only a prediction,
   predicted against a-posteriori standard deviations.
8. Conventions used in the numbers.

Optional inputs are plain data, so other solvers can feed the report (all may be None):

``run``
    :class:`core.pipeline.PipelineRun`: gives each camera's dots and residuals (sections 4, 5).
``truth``
    ``{camera name: TsaiCamera}`` (the true cameras), or ``{"cameras": {name: TsaiCamera},
    "points_world_m": {name: (N, 3) true dot positions, m}, "placements": {id: {"corner_m": [x, y],
    "yaw_deg": yaw}} or [Placement]}``. The world error of a camera is measured by projecting the
    true dot positions through the TRUE camera (their true image positions), back-projecting those
    pixels through the ESTIMATED camera onto the dots' plane and comparing with the true
    positions. Without true dot positions, the run's dot positions (the survey's nominal ones) are
    used, else a 9 x 7 grid of floor points seen by the true camera.
``predicted``
    ``{camera name: {"position_m": [sx, sy, sz] (std, m), "f_mm": std, "kappa1_per_mm2": std}}``
    (the result's ``std`` block layout; a value may also be a camera entry holding ``std``), or a
    result-like ``{"cameras": [{"name", "std"}]}``. Default: the result's a-posteriori std.
``network``
    Outputs of a joint (network) solve: ``"placements"``: [{``id``, ``corner_m``, ``yaw_deg``,
    ``kind``, ``correction_mm`` ([dx, dy] world axes, or a number), ``correction_yaw_deg``,
    ``std_m`` or ``std_mm`` (number or [sx, sy]), ``std_yaw_deg``}] merged by id over the result's
    ``placements``; ``"loop_closure"``: a number (mm) or a {name: value} mapping (e.g.
    ``{"misfit_mm": [dx, dy], "std_mm": s, "n_adjoinments": n}``); ``"residuals_px"`` /
    ``"points_px"``: {camera name: (N, 2)} residuals and dots after the joint solve; ``"summary"``:
    {name: value} extra figures.
``site``
    :class:`core.plan.site.Site` or a site dict (``floor_m``, ``walls_m``, ``cameras`` with
    ``name`` / ``position_m``): drawn on the floor map (planned cameras as hollow squares).
"""

from __future__ import annotations

import dataclasses
import datetime
from collections.abc import Mapping
from pathlib import Path

from ..errors import InputError
from ..io.survey import RESULT_FORMAT, atomic_write_text, load_result
from ..target import DominoTarget
from .drawing import MAP_WIDTH_PX, _save_png
from .figures import (
    RESIDUAL_ARROW_FRACTION,
    RESIDUAL_MAX_WIDTH_PX,
    _floor_map_figure,
    _placement_figure,
    _residual_figure,
)
from .gather import _accuracy, _gather_cameras, _gather_placements, _gather_predicted, _gather_truth, _safe_name
from .html import (
    _CSS,
    _e,
    _section_accuracy,
    _section_cameras,
    _section_conventions,
    _section_failures,
    _section_floor,
    _section_placements,
    _section_residuals,
    _section_summary,
)

__all__ = ["MAP_WIDTH_PX", "REPORT_FILES_DIR", "RESIDUAL_ARROW_FRACTION", "RESIDUAL_MAX_WIDTH_PX", "write_report"]

#: Folder (inside the output folder) holding the report's figures.
REPORT_FILES_DIR = "report_files"


# ----------------------------------------------------------------------------- public API
def write_report(
    out_dir,
    result: Mapping | str | Path | None = None,
    *,
    run=None,
    truth=None,
    predicted=None,
    network: Mapping | None = None,
    site=None,
    title: str | None = None,
) -> Path:
    """Write ``out_dir/report.html`` and its PNG figures in ``out_dir/report_files/``.

    Never fails because a camera failed or an optional input is missing: the sections say what
    is missing instead. See the module docstring for the sections and the optional inputs.

    Args:
        out_dir: output folder (created).
        result: the result dict (CONTRACT.md ``domino-result/1``) or the path of result.json;
            None: ``run.result``.
        run: the :class:`core.pipeline.PipelineRun` (dots and residuals per camera), optional.
        truth: true cameras (and optionally true dot / placement positions), optional.
        predicted: predicted std per camera, optional.
        network: joint-solve outputs (placement corrections, loop closure, residuals), optional.
        site: :class:`core.plan.site.Site` or a site dict, optional.
        title: page title (default "Domino Grid calibration report").

    Returns:
        The path of report.html.

    Raises:
        InputError: the result (or an optional input) is malformed.
    """
    if result is None:
        if run is None:
            raise InputError("write_report needs a result (dict or result.json path) or a pipeline run")
        result = run.result
    if isinstance(result, (str, Path)):
        result = load_result(result)
    if not isinstance(result, Mapping):
        raise InputError(f"the result must be a dict (domino-result/1), got {type(result).__name__}")
    result = dict(result)
    if result.get("format") not in (None, RESULT_FORMAT):
        raise InputError(f"is {result.get('format')!r}, expected {RESULT_FORMAT!r}", path="<result>", field="format")
    if not isinstance(result.get("cameras", []), list):
        raise InputError("must be a list", path="<result>", field="cameras")
    out = Path(out_dir)
    files = out / REPORT_FILES_DIR
    target = run.survey.target if run is not None and getattr(run, "survey", None) is not None else DominoTarget()

    cams = _gather_cameras(result, run, network)
    tr = _gather_truth(truth)
    pred = _gather_predicted(predicted)
    placements = _gather_placements(result, network, run)

    used: set[str] = {"floor_map", "placements"}
    drawn = []
    for c in cams:
        if c.camera is not None and c.points_px is not None and c.residuals_px is not None and len(c.points_px):
            rel = f"{REPORT_FILES_DIR}/residuals_{_safe_name(c.name, used)}.png"
            _save_png(out / rel, _residual_figure(c))
            c = dataclasses.replace(c, figure=rel)
        drawn.append(c)
    cams = drawn
    floor_fig = placement_fig = None
    img = _floor_map_figure(cams, site, placements, target)
    if img is not None:
        floor_fig = f"{REPORT_FILES_DIR}/floor_map.png"
        _save_png(out / floor_fig, img)
    img = _placement_figure(placements, target)
    if img is not None:
        placement_fig = f"{REPORT_FILES_DIR}/placements.png"
        _save_png(out / placement_fig, img)
    files.mkdir(parents=True, exist_ok=True)

    acc = _accuracy(cams, tr, pred, run)
    title = title or "Domino Grid calibration report"
    stamp = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    body = "".join(
        [
            f'<h1>{_e(title)}</h1><p class="note">Written {_e(stamp)} by Domino Grid. Sections: '
            '<a href="#summary">summary</a> &middot; <a href="#cameras">cameras</a> &middot; '
            '<a href="#failures">what failed</a> &middot; <a href="#residuals">residuals</a> &middot; '
            '<a href="#floor-map">floor map</a> &middot; <a href="#placements">placements</a> &middot; '
            '<a href="#accuracy">accuracy</a> &middot; <a href="#conventions">conventions</a></p>',
            _section_summary(result, cams, acc, placements, network),
            _section_cameras(cams),
            _section_failures(cams),
            _section_residuals(cams),
            _section_floor(floor_fig, cams),
            _section_placements(placements, placement_fig, network),
            _section_accuracy(cams, acc, pred, tr, placements),
            _section_conventions(),
        ]
    )
    page = (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{_e(title)}</title>'
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><style>{_CSS}</style></head>'
        f"<body>\n{body}\n</body></html>\n"
    )
    return atomic_write_text(out / "report.html", page)
