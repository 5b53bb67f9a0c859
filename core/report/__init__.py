"""The calibration report: one self-contained HTML file a site engineer reads first and can mail or print.

:func:`write_report` writes ``OUT/report.html`` atomically: every figure is embedded (data URIs: PNG,
JPEG over photos), so the file alone shows everything, offline; a print stylesheet keeps figures with
their captions and fits the tables on A4 and Letter (print to PDF from the browser: File > Print >
Save as PDF). Figures are drawn with OpenCV and numpy only (:mod:`core.report.figures`). In order:

1. **Verdict** (:mod:`core.report.verdict`): PASS / CHECK / FAIL against the stated tolerance, the
   floor accuracy in mm, the check tiles' error, and what to redo; what changed since the previous
   result in the output folder, when there is one.
2. **Cameras, worst first**: a traffic light per camera with its findings and actions.
3. **Check tiles and tile findings**.
4. **Floor map**: predicted floor-error heatmap, cameras and tiles with 1-sigma ellipses.
5. **Residuals**: all residuals against the expected noise, then per camera over its photo at one
   magnification for every camera, with a histogram and residual vs radius (at more than
   ``FIGURE_LIMIT`` cameras: the flagged ones and the worst few; ``all_figures`` for every one).
6. **Tile placements**: corrections and ellipses, the placement table, loop closure.
7. **Accuracy**: predicted against achieved (with ground truth: the demo, benchmarks).
8. **Appendix**: solver details, camera parameters, what failed, conventions.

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

import datetime
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..io.survey import RESULT_FORMAT, atomic_write_text, load_result
from ..target import DominoTarget
from .drawing import MAP_WIDTH_PX
from .figures import (
    RESIDUAL_ARROW_FRACTION,
    RESIDUAL_MAX_WIDTH_PX,
    common_magnification,
    floor_map_figure,
    placement_figure,
    residual_figure,
    residual_histogram_figure,
)
from .front import section_changes, section_checks, section_lights, section_verdict
from .gather import _Accuracy, _accuracy, _gather_cameras, _gather_placements, _gather_predicted, _gather_truth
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
    _section_solver,
)
from .verdict import Verdict, compare_with_previous, decide, tolerance_for

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ..hints import PathLike
    from ..pipeline import PipelineRun
    from ..plan.site import Site
    from ..report.gather import _Cam
    from ..sim.synthetic.survey_truth import SurveyTruth

__all__ = [
    "FIGURE_LIMIT",
    "MAP_WIDTH_PX",
    "REPORT_FILES_DIR",
    "RESIDUAL_ARROW_FRACTION",
    "RESIDUAL_MAX_WIDTH_PX",
    "truth_errors",
    "truth_errors_for",
    "write_report",
]

#: Folder of the figures of reports before they became one file (no longer written).
REPORT_FILES_DIR = "report_files"
#: Above this many calibrated cameras, per-camera figures are drawn for the flagged cameras and the
#: ``WORST_FEW`` worst of the rest only (``all_figures=True``: every camera).
FIGURE_LIMIT = 24
WORST_FEW = 6


def truth_errors_for(run: PipelineRun, truth: SurveyTruth | Mapping) -> dict:
    """:func:`truth_errors` of a pipeline run against ``truth`` (see write_report's ``truth``)."""
    cams = _gather_cameras(run.result, run, None)
    return truth_errors(cams, _accuracy(cams, _gather_truth(truth), {}, run))


def truth_errors(cams: Sequence[_Cam], acc: Sequence[_Accuracy]) -> dict:
    """{camera name: {"world_rms_mm", "world_std_mm", "centre_err_mm", "centre_std_mm"}} for the verdict's
    ground-truth flags, from the report's accuracy rows."""
    entries = {c.name: c.entry for c in cams}
    out = {}
    for a in acc:
        we = a.world_err_mm
        out[a.name] = {
            "world_rms_mm": float(np.sqrt(np.mean(we**2))) if we.size else None,
            "world_std_mm": (entries.get(a.name) or {}).get("world_std_mm"),
            "centre_err_mm": (a.centre_err_m * 1000.0).tolist() if a.centre_err_m is not None else None,
            "centre_std_mm": (a.pos_std_m * 1000.0).tolist() if a.pos_std_m is not None else None,
        }
    return out


def write_report(
    out_dir: PathLike,
    result: Mapping | str | Path | None = None,
    *,
    run: PipelineRun | None = None,
    truth: SurveyTruth | Mapping | None = None,
    predicted: Mapping | None = None,
    network: Mapping | None = None,
    site: Site | None = None,
    title: str | None = None,
    verdict: Verdict | None = None,
    tolerance_mm: float | None = None,
    previous: Mapping | None = None,
    all_figures: bool = False,
) -> Path:
    """Write ``out_dir/report.html``, one self-contained file (see the module docstring).

    Never fails because a camera failed or an optional input is missing: the sections say what
    is missing instead.

    Args:
        out_dir: output folder (created).
        result: the result dict (``domino-result/1``) or the path of result.json; None: ``run.result``.
        run: the :class:`core.pipeline.PipelineRun` (dots, residuals, photos, covariances), optional.
        truth: true cameras (and optionally true dot / placement positions), optional.
        predicted: predicted std per camera, optional.
        network: joint-solve outputs (placement corrections, loop closure, residuals, used dots), optional.
        site: :class:`core.plan.site.Site` or a site dict, optional.
        title: page title (default "Domino Grid calibration report").
        verdict: the verdict (``calibrate`` decides it once for result.json and the report); None:
            decided here against ``tolerance_mm`` (else the survey's plan prediction, else 5 mm).
        tolerance_mm: see ``verdict``.
        previous: the previous run's result dict (a re-shoot): the report says what changed.
        all_figures: per-camera figures for every camera even above ``FIGURE_LIMIT`` cameras.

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
    survey = getattr(run, "survey", None) if run is not None else None
    target = survey.target if survey is not None else DominoTarget()

    cams = _gather_cameras(result, run, network)
    tr = _gather_truth(truth)
    pred = _gather_predicted(predicted)
    placements = _gather_placements(result, network, run)
    acc = _accuracy(cams, tr, pred, run)
    if verdict is None:
        extra = dict(getattr(survey, "extra", None) or {})
        pwe = extra.get("predicted_world_error_mm")
        try:
            tol = tolerance_for(tolerance_mm, pwe if isinstance(pwe, (int, float)) else None)
        except ValueError as exc:
            raise InputError(str(exc), field="tolerance_mm") from None
        planned = {c.name: c.position_hint_m for c in survey.photos if c.position_hint_m is not None} if survey else {}
        verdict = decide(result, tol, planned_positions_m=planned, truth_errors=truth_errors(cams, acc) or None)
    changes = compare_with_previous(result, previous) if isinstance(previous, Mapping) else None

    # figures: per camera in the order of the camera table (worst first)
    by_name = {c.name: c for c in cams}
    drawable = [
        by_name[v.name]
        for v in verdict.cameras
        if v.name in by_name
        and by_name[v.name].camera is not None
        and by_name[v.name].points_px is not None
        and by_name[v.name].residuals_px is not None
        and len(by_name[v.name].points_px)  # type: ignore[arg-type]  # checked on the line above
    ]
    chosen, note = drawable, ""
    if len(drawable) > FIGURE_LIMIT and not all_figures:
        lights = {v.name: v.light for v in verdict.cameras}
        flagged = [c for c in drawable if lights.get(c.name) != "green"]
        rest = sorted(
            (c for c in drawable if lights.get(c.name) == "green"), key=lambda c: -float(c.entry.get("rms_px") or 0.0)
        )
        chosen = (flagged + rest[:WORST_FEW])[:FIGURE_LIMIT]
        note = (
            f"Per-camera figures are shown for {len(chosen)} of {len(drawable)} cameras: the flagged ones and the "
            f"{WORST_FEW} worst of the others by RMS, worst first, at most {FIGURE_LIMIT}; run calibrate with "
            "--all-figures for every camera."
        )
    mag = common_magnification(drawable) if drawable else None
    res_figs = {c.name: residual_figure(c, mag, sigma_px=c.sigma_px) for c in chosen}  # type: ignore[arg-type]  # chosen: mag is set
    sig = next((c.sigma_px for c in cams if c.sigma_px), None)
    hist = residual_histogram_figure(drawable, sig) if drawable else None
    pcov = {}
    net = getattr(run, "network", None) if run is not None else None
    cov = getattr(net, "covariance", None) if net is not None else None
    if cov is not None and getattr(cov, "placement_cov", None) is not None:
        pcov = {pid: np.asarray(cov.placement_cov[k])[:2, :2] for k, pid in enumerate(cov.placement_ids)}
    floor_fig = floor_map_figure(
        cams, site, placements, target, placement_cov=pcov, tolerance_mm=verdict.tolerance.value_mm
    )
    placement_fig = placement_figure(placements, target, placement_cov=pcov)

    title = title or "Domino Grid calibration report"
    stamp = datetime.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")
    body = "".join(
        [
            section_verdict(verdict, result, cams),
            f'<h1>{_e(title)}</h1><p class="note">Written {_e(stamp)} by Domino Grid. '
            '<span class="toc">Sections: <a href="#lights">cameras</a> &middot; <a href="#floor-map">floor map</a> '
            '&middot; <a href="#residuals">residuals</a> &middot; <a href="#placements">placements</a> &middot; '
            '<a href="#accuracy">accuracy</a> &middot; appendix: <a href="#summary">solver</a>, '
            '<a href="#cameras">camera parameters</a>, <a href="#failures">what failed</a>, '
            '<a href="#conventions">conventions</a></span></p>',
            section_lights(verdict, cams),
            section_checks(verdict, result),
            section_changes(*changes) if changes is not None else "",
            _section_floor(floor_fig, cams),
            _section_residuals(cams, res_figs, hist, mag, note),
            _section_placements(placements, placement_fig, network),
            _section_accuracy(cams, acc, pred, tr, placements),
            '<h2 id="appendix">Appendix</h2>',
            _section_solver(result, cams, acc, placements, network),
            _section_cameras(cams),
            _section_failures(cams),
            _section_conventions(),
        ]
    )
    page = (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{_e(verdict.word)} - {_e(title)}</title>"
        f'<meta name="viewport" content="width=device-width, initial-scale=1"><style>{_CSS}</style></head>'
        f"<body>\n{body}\n</body></html>\n"
    )
    return atomic_write_text(out / "report.html", page)
