"""`plan SITE.json --out DIR`: tile layout and leapfrog steps for the planned cameras (docs/file_format.md).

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
        "--share-quality",
        type=float,
        default=None,
        metavar="R",
        help="a grid that other cameras of the step see on the same tiles may span down to R times the "
        "camera's best grid (0 < R <= 1, default 0.05; plans with twice that are tried too and kept when "
        "they move as few tiles): lower, fewer tile moves; higher, wider grids",
    )
    parser.add_argument(
        "--margin-px",
        type=float,
        default=None,
        metavar="PX",
        help="keep grid dots this many pixels inside the image border (default 8)",
    )
    parser.add_argument(
        "--aim-tolerance-deg",
        type=float,
        default=None,
        metavar="DEG",
        help="cameras may point up to DEG degrees off their planned aim (already mounted, aim estimated): "
        "every grid stays complete and no stray dot comes into view for any such aim; more tile moves "
        "(sample site: 38 at 0, 51 at 1 deg). Default 0: cameras aimed to the plan by their live view",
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
    parser.add_argument(
        "--strategy",
        choices=("auto", "blocks", "cameras"),
        default="auto",
        help="blocks: cover the cameras with shared tile blocks along a cheap tour; cameras: one camera "
        "after the other; auto (default): plan both, keep the one moving fewer tiles",
    )
    parser.add_argument(
        "--no-extra-photos",
        action="store_true",
        help="one photo per camera: no extra photos <camera>.sNN in the further steps where a fixed camera "
        "sees a complete grid (by default they are planned where they lower the predicted world error)",
    )
    parser.add_argument(
        "--all-extra-photos",
        action="store_true",
        help="every camera fixed: an extra photo <camera>.sNN in EVERY further step where it sees a complete grid, "
        "whether or not it lowers the predicted world error (the command lists the possible ones either way)",
    )
    parser.add_argument(
        "--close-loop",
        action="store_true",
        help="end the chain where it began: after the last camera, lay the tiles on into the view of a first-step "
        "camera (fixed) and photograph them again (<camera>.sNN); costs a few moves, cuts the open chain's drift "
        "where the route returns near its start",
    )
    parser.add_argument("--no-crew-sheets", action="store_true", help="do not draw the per-step crew sheets")
    parser.add_argument("--no-coverage", action="store_true", help="do not compute or draw the coverage maps")
    parser.add_argument(
        "--resolution",
        type=float,
        default=None,
        metavar="M",
        help="coverage raster cell size in metres (default 0.05, coarser when the cameras' footprints are too big "
        "for that: the command says so)",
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
#: Memory the coverage raster may take (the planning itself stays well under 1 GB on 1 km floors).
COVERAGE_MAX_BYTES = 1.0e9
DEFAULT_RESOLUTION_M = 0.05


def _coverage_resolution(site, requested_m: float | None):
    """(resolution, extent) of the coverage raster, decided before anything runs: the requested
    resolution when it fits :data:`COVERAGE_MAX_BYTES` (else InputError saying what would), the
    default 0.05 m or the finest that fits when none was asked for (said on stderr)."""
    from ..core.errors import InputError
    from ..core.plan.coverage import (
        COVERAGE_BYTES_PER_CELL,
        coverage_cells,
        coverage_extent_m,
        coverage_resolution_for,
    )

    extent = coverage_extent_m([(c.name, c.to_camera()) for c in site.cameras], site.floor_m)
    span = extent[1] - extent[0]
    res = DEFAULT_RESOLUTION_M if requested_m is None else requested_m
    need = coverage_cells(extent, res) * COVERAGE_BYTES_PER_CELL
    if need <= COVERAGE_MAX_BYTES:
        return res, extent
    fit = coverage_resolution_for(extent, COVERAGE_MAX_BYTES)
    what = f"coverage at {res:g} m over {span[0]:.0f} x {span[1]:.0f} m needs about {need / 1e9:.1f} GB"
    if requested_m is not None:
        raise InputError(f"{what}: use --resolution {fit:g} (or --no-coverage)", field="--resolution")
    stderr(f"domino plan: {what}; the coverage maps use {fit:g} m (set --resolution to change)")
    return fit, extent


def run(args: argparse.Namespace) -> int:
    from ..core.errors import InputError
    from ..core.io.outputs import MANIFEST, RunOutputs, check_no_overlap, check_output_dir, command_line
    from ..core.io.plan import write_plan_outputs
    from ..core.plan.leapfrog import PlanOptions, plan_site
    from ..core.plan.site import load_site
    from ._common import number_flag

    kw = {
        "order": args.order,
        "strategy": args.strategy,
        "extra_photos": not args.no_extra_photos,
        "all_extra_photos": args.all_extra_photos,
        "close_loop": args.close_loop,
    }
    for flag, on in (("--all-extra-photos", args.all_extra_photos), ("--close-loop", args.close_loop)):
        if on and args.no_extra_photos:
            raise InputError("needs extra photos, which --no-extra-photos turns off: drop one of the two", field=flag)
    # every flag first, in one line each, before the site is read
    if args.min_quality is not None:
        number_flag(args.min_quality, "--min-quality", example="0.5")
        if not 0.0 < args.min_quality <= 1.0:
            raise InputError("must be in (0, 1], e.g. 0.5", field="--min-quality")
        kw["min_quality_ratio"] = args.min_quality
    if args.share_quality is not None:
        number_flag(args.share_quality, "--share-quality", example="0.1")
        if not 0.0 < args.share_quality <= 1.0:
            raise InputError("must be in (0, 1], e.g. 0.1", field="--share-quality")
        kw["share_quality_ratio"] = args.share_quality
    if args.margin_px is not None:
        number_flag(args.margin_px, "--margin-px", example="8")
        if not 0.0 <= args.margin_px < 100:
            raise InputError("must be between 0 and 100 pixels, e.g. 8", field="--margin-px")
        kw["margin_px"] = args.margin_px
    if args.aim_tolerance_deg is not None:
        number_flag(args.aim_tolerance_deg, "--aim-tolerance-deg", example="1")
        if not 0.0 <= args.aim_tolerance_deg <= 10.0:
            raise InputError("must be between 0 and 10 degrees, e.g. 1", field="--aim-tolerance-deg")
        kw["aim_tolerance_deg"] = args.aim_tolerance_deg
    number_flag(args.resolution, "--resolution", positive=True, minimum=0.001, maximum=10.0, example="0.05")
    if args.survey_tiles < 0:
        raise InputError("must be 0 or more, e.g. 4", field="--survey-tiles")
    number_flag(args.survey_sigma_mm, "--survey-sigma-mm", positive=True, maximum=100.0, example="2")
    if not args.survey_sigma_mm < 100.0:
        raise InputError("must be a positive measuring error in mm below 100, e.g. 2", field="--survey-sigma-mm")
    out = check_output_dir(args.out)
    site = load_site(args.site)
    coverage_plan = None if args.no_coverage else _coverage_resolution(site, args.resolution)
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
        curve = " -> ".join(f"{v:.1f}" for v in rec.joint_dot_std_rms_mm)
        stderr(
            f"survey tiles {', '.join(rec.ids)}: predicted world error {curve} mm RMS (none, then one more "
            "tile at a time)"
        )
    coverage = None
    if coverage_plan is not None:
        from ..core.plan.coverage import coverage_for_site

        res, extent = coverage_plan
        coverage = coverage_for_site(site, resolution_m=res, extent_m=extent, max_cells=2**62)
    with RunOutputs(out, kind=NAME, command=command_line(), known=PLAN_SET, inputs=inputs) as ro:
        written = write_plan_outputs(
            site,
            plan,
            str(ro.staging),
            crew_sheets=not args.no_crew_sheets,
            coverage=coverage,
            coverage_maps=not args.no_coverage,
        )
        ro.commit()
    # the paths where the files now are (they were written into the staging folder)
    written = {k: os.path.join(args.out, os.path.relpath(str(v), str(ro.staging))) for k, v in written.items()}
    n_sheets = sum(1 for k in written if k.startswith("crew_sheet_"))
    n_planned, n_all = len(plan.cameras), len(site.cameras)
    n_extra = len(plan.extra_photos)
    pred = plan.joint_dot_std_rms_mm
    stdout(
        f"planned {n_planned}/{n_all} cameras: {len(plan.steps)} steps, {plan.moves_total} tile moves, "
        f"{plan.carry_m_total:.1f} m carried"
        + (f", {n_extra} extra photos of fixed cameras" if n_extra else "")
        + (f", predicted world error {pred:.1f} mm RMS" if pred is not None else "")
        + f"; wrote {written['plan']}, {written['survey']}"
        + (f", {n_sheets} crew sheets" if n_sheets else "")
        + (", coverage maps" if "coverage_density" in written else "")
    )
    possible = plan.stats.get("extra_candidate_names") or []
    if possible:
        stdout(
            f"extra photos possible (a fixed camera sees a complete grid in a further step): {', '.join(possible)}; "
            f"planned {n_extra}"
            + ("" if n_extra == len(possible) else " (they do not lower the predicted error; --all-extra-photos)")
        )
    for w in plan.warnings:
        stderr(f"domino plan: warning: {w}")
    fp = site.floorplan_path()
    if fp and not os.path.isfile(fp):
        stderr(
            f"domino plan: warning: {args.site}: floorplan.image {fp} not found: "
            "the crew sheets are drawn without it (fix the path, relative to the site file)"
        )
    if plan.joint_dot_std_rms_mm is None and plan.stats.get("prediction_error"):
        stderr(f"domino plan: warning: no predicted world error in survey.json: {plan.stats['prediction_error']}")
    for name, reason in plan.unplanned:
        stderr(f"domino plan: {name} not planned: {reason}")
    return 0 if not plan.unplanned else 1
