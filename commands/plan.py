"""`plan SITE.json --out DIR`: tile layout and leapfrog steps for the planned cameras (CONTRACT.md).

Writes ``DIR/plan.json`` (``domino-plan/1``), ``DIR/survey.json`` (``domino-survey/1`` skeleton,
planned cameras only, no images), one crew sheet per step in ``DIR/crew_sheets/`` and the
coverage maps ``DIR/coverage_density.png`` / ``DIR/coverage_overlap.png``. Exit 0 when every
camera is planned, 1 when any is not (reasons in plan.json and on stderr), 2 for a bad site file.
"""

from __future__ import annotations

import argparse
import os

from ._common import stderr, stdout

NAME = "plan"
HELP = "tile layout and leapfrog steps for the planned cameras; writes a survey skeleton"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("site", metavar="SITE.json", help="site file (format domino-site/1)")
    parser.add_argument("--out", metavar="DIR", required=True, help="output folder (created if missing)")
    parser.add_argument(
        "--order",
        choices=("auto", "tsp", "site"),
        default="auto",
        help="camera order: shortest walking path (tsp), the site file's order, or the better of both (auto, default)",
    )
    parser.add_argument(
        "--min-quality",
        type=float,
        default=None,
        metavar="R",
        help="accept grids spanning at least R times the image area of a camera's best grid "
        "(0 < R <= 1, default 0.5); higher: better calibration, more tile moves",
    )
    parser.add_argument(
        "--margin-px",
        type=float,
        default=None,
        metavar="PX",
        help="keep grid dots this many pixels inside the image border (default 8)",
    )
    parser.add_argument(
        "--survey-tiles",
        type=int,
        default=0,
        metavar="N",
        help="recommend N tiles whose corner the crew measures from the walls (marked surveyed in "
        "survey.json and on the crew sheets): they pin the tile chain's drift down; 4-6 "
        "typically cut the predicted world error several times, and the command prints "
        "the predicted error after each one (default 0)",
    )
    parser.add_argument(
        "--survey-sigma-mm",
        type=float,
        default=2.0,
        metavar="MM",
        help="how well the crew measures a surveyed tile's corner (default 2 mm)",
    )
    parser.add_argument("--no-crew-sheets", action="store_true", help="do not draw the per-step crew sheets")
    parser.add_argument("--no-coverage", action="store_true", help="do not compute or draw the coverage maps")
    parser.add_argument(
        "--resolution", type=float, default=0.05, metavar="M", help="coverage raster cell size in metres (default 0.05)"
    )
    parser.add_argument("--progress", action="store_true", help="report progress on stderr")


def _throttled_progress():
    from ..core.progress import stderr_progress

    inner = stderr_progress("domino plan")
    last = {"frac": -1.0}

    def _p(done: int, total: int, message: str) -> None:
        frac = done / total if total else 1.0
        if frac >= 1.0 or frac - last["frac"] >= 0.1:
            last["frac"] = frac
            inner(done, total, message)

    return _p


#: What `plan` writes at the top of its output folder (the set replaced by a later plan run).
PLAN_SET = (
    "plan.json",
    "survey.json",
    "crew_sheets",
    "crew_sheets.html",
    "coverage_density.png",
    "coverage_overlap.png",
)
#: Most coverage raster cells (a 0.05 m raster over 250 x 250 m is 25 million).
MAX_COVERAGE_CELLS = 50_000_000


def _write_predicted_world_error(site, plan, survey_path, predicted_mm: float | None) -> None:
    """Put the plan's predicted world error (RMS length at the dots, mm, sigma 0.1 px) into survey.json
    as the top-level ``predicted_world_error_mm``: ``calibrate``'s default tolerance is 1.5x it."""
    import json
    import math

    from ..core.plan.site import write_json_atomic

    with open(survey_path, encoding="utf-8") as fh:
        data = json.load(fh)
    if "predicted_world_error_mm" in data or not plan.cameras:
        return
    if predicted_mm is None:
        from ..core.calib.network_solver import NetworkPhoto
        from ..core.plan.prediction import DEFAULT_SIGMA_PX
        from ..core.plan.survey_points import predicted_world_std_mm

        photos = [
            NetworkPhoto(
                name=c.name,
                initial_camera=site.camera(c.name).to_camera(),
                grid=c.grid,
                step=c.step,
                focal_length_mm=site.camera(c.name).focal_length_mm,
            )
            for c in plan.cameras
        ]
        predicted_mm = predicted_world_std_mm(photos, plan.placements, plan.target, DEFAULT_SIGMA_PX)
    if predicted_mm is not None and math.isfinite(predicted_mm):
        data["predicted_world_error_mm"] = round(float(predicted_mm), 3)
        write_json_atomic(survey_path, data)


def run(args: argparse.Namespace) -> int:
    from ..core.errors import InputError
    from ..core.io.outputs import MANIFEST, RunOutputs, check_no_overlap, check_output_dir, command_line
    from ..core.io.plan import write_plan_outputs
    from ..core.plan.leapfrog import PlanOptions, plan_site
    from ..core.plan.site import load_site
    from ._common import number_flag

    kw = {"order": args.order}
    # every flag first, in one line each, before the site is read
    if args.min_quality is not None:
        number_flag(args.min_quality, "--min-quality", example="0.5")
        if not 0.0 < args.min_quality <= 1.0:
            raise InputError("must be in (0, 1], e.g. 0.5", field="--min-quality")
        kw["min_quality_ratio"] = args.min_quality
    if args.margin_px is not None:
        number_flag(args.margin_px, "--margin-px", example="8")
        if not 0.0 <= args.margin_px < 100:
            raise InputError("must be between 0 and 100 pixels, e.g. 8", field="--margin-px")
        kw["margin_px"] = args.margin_px
    number_flag(args.resolution, "--resolution", positive=True, minimum=0.001, maximum=10.0, example="0.05")
    if args.survey_tiles < 0:
        raise InputError("must be 0 or more, e.g. 4", field="--survey-tiles")
    number_flag(args.survey_sigma_mm, "--survey-sigma-mm", positive=True, maximum=100.0, example="2")
    if not args.survey_sigma_mm < 100.0:
        raise InputError("must be a positive measuring error in mm below 100, e.g. 2", field="--survey-sigma-mm")
    out = check_output_dir(args.out)
    site = load_site(args.site)
    if not args.no_coverage:
        import numpy as np

        lo, hi = site.floor_m.min(axis=0), site.floor_m.max(axis=0)
        cells = float(np.prod((hi - lo) / args.resolution + 1))
        if cells > MAX_COVERAGE_CELLS:
            raise InputError(
                f"{args.resolution} m cells over this {hi[0] - lo[0]:.0f} x {hi[1] - lo[1]:.0f} m floor make "
                f"{cells:.3g} cells (at most {MAX_COVERAGE_CELLS:.0e}): choose a coarser --resolution",
                field="--resolution",
            )
    inputs = [("site file", args.site)]
    if site.floorplan_path():
        inputs.append(("floorplan image", site.floorplan_path()))
    out_items = [(n, str(out / n), n == "crew_sheets") for n in (*PLAN_SET, MANIFEST)]
    check_no_overlap(inputs, out_items)
    progress = _throttled_progress() if args.progress else None
    plan = plan_site(site, PlanOptions(**kw), progress=progress)
    if args.survey_tiles:
        from ..core.plan.survey_points import plan_with_survey_points

        plan, rec = plan_with_survey_points(
            site, plan, args.survey_tiles, sigma_m=args.survey_sigma_mm / 1000.0, progress=progress
        )
        curve = " -> ".join(f"{v:.1f}" for v in rec.world_std_mm)
        stderr(
            f"survey tiles {', '.join(rec.ids)}: predicted world error {curve} mm RMS (none, then one more "
            "tile at a time)"
        )
    coverage = None
    if not args.no_coverage:
        from ..core.plan.coverage import coverage_for_site

        coverage = coverage_for_site(site, resolution_m=args.resolution)
    with RunOutputs(out, kind=NAME, command=command_line(), known=PLAN_SET, inputs=inputs) as ro:
        written = write_plan_outputs(
            site,
            plan,
            str(ro.staging),
            crew_sheets=not args.no_crew_sheets,
            coverage=coverage,
            coverage_maps=not args.no_coverage,
        )
        _write_predicted_world_error(site, plan, written["survey"], rec.world_std_mm[-1] if args.survey_tiles else None)
        ro.commit()
    # the paths where the files now are (they were written into the staging folder)
    written = {k: os.path.join(args.out, os.path.relpath(str(v), str(ro.staging))) for k, v in written.items()}
    n_sheets = sum(1 for k in written if k.startswith("crew_sheet_"))
    n_planned, n_all = len(plan.cameras), len(site.cameras)
    stdout(
        f"planned {n_planned}/{n_all} cameras: {len(plan.steps)} steps, {plan.moves_total} tile moves, "
        f"{plan.carry_m_total:.1f} m carried; wrote {written['plan']}, {written['survey']}"
        + (f", {n_sheets} crew sheets" if n_sheets else "")
        + (", coverage maps" if "coverage_density" in written else "")
    )
    for w in plan.warnings:
        stderr(f"domino plan: warning: {w}")
    for name, reason in plan.unplanned:
        stderr(f"domino plan: {name} not planned: {reason}")
    return 0 if not plan.unplanned else 1
