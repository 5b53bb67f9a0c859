"""`calibrate SURVEY.json... --out DIR`: find the grids, solve every camera, write the results.

Writes ``DIR/result.json`` (CONTRACT.md domino-result/1), ``DIR/undistorted/<camera>.png`` (photos
with kappa1 removed) and, when bpy is importable, ``DIR/calibrated.blend`` with one calibrated
camera per solved survey camera, its undistorted photo as background. Several surveys in one
call go to ``DIR/<survey file stem>/`` each, with a summary line per survey.
Exit 0 when every camera of every survey is solved, 1 when any failed, 2 for bad input.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..core import progress as progress_mod
from ..core.errors import InputError
from ..core.io.survey import load_survey, write_json
from ..core.pipeline import PipelineOptions, calibrate_survey
from ._common import have_bpy, output_dir, stderr

NAME = "calibrate"
HELP = "find the dot grid in every photo of a survey and calibrate every camera (jointly with placements)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("surveys", nargs="*", metavar="SURVEY.json", help="survey file(s) (domino-survey/1)")
    parser.add_argument(
        "--from-blend",
        nargs="?",
        const="",
        metavar="FILE.blend",
        help="calibrate the cameras of a .blend (photo and grid set in the Calibrate panel); "
        "without FILE: the file Blender has open",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--polarity", choices=("light", "dark", "auto"), help="dot polarity (default: the survey's)")
    parser.add_argument("--sigma-px", type=float, help="dot localisation std in px (default: from the residuals)")
    parser.add_argument("--per-camera", action="store_true", help="solve each camera alone (no joint solve)")
    parser.add_argument("--no-blend", action="store_true", help="do not write calibrated.blend")
    parser.add_argument("--no-report", action="store_true", help="do not write report.html")
    parser.add_argument("--export-opencv", metavar="FILE.yaml", help="also write the cameras as OpenCV YAML")
    parser.add_argument("--export-colmap", metavar="DIR", help="also write COLMAP text (cameras.txt, images.txt)")
    parser.add_argument(
        "--tolerance-mm",
        type=float,
        metavar="MM",
        help="floor accuracy (RMS, mm) the verdict PASS / CHECK / FAIL is decided against (default: 1.5x the "
        "plan's predicted_world_error_mm in the survey, else 5 mm); the exit code does not depend on it",
    )
    parser.add_argument(
        "--all-figures",
        action="store_true",
        help="draw the per-camera figures of every camera in report.html (default: the flagged and worst few "
        "when there are many cameras)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def run(args: argparse.Namespace) -> int:
    if args.from_blend is not None:
        if args.surveys:
            raise InputError("give survey files or --from-blend, not both")
        return _run_from_blend(args)
    if not args.surveys:
        raise InputError("give at least one SURVEY.json (or --from-blend FILE.blend)")
    if args.tolerance_mm is not None and not (math.isfinite(args.tolerance_mm) and args.tolerance_mm > 0):
        raise InputError(f"must be a positive number of mm, e.g. 4, got {args.tolerance_mm}", field="--tolerance-mm")
    out_root = output_dir(args.out)
    surveys = [load_survey(p) for p in args.surveys]  # all inputs validated before any work
    opts = PipelineOptions(polarity=args.polarity, sigma_px=args.sigma_px, joint=not args.per_camera)
    failed_any = False
    for path, survey in zip(args.surveys, surveys):
        out = out_root if len(surveys) == 1 else output_dir(str(out_root / Path(path).stem))
        prog = None if args.quiet else progress_mod.stderr_progress(f"calibrate {Path(path).name}")
        run_ = calibrate_survey(survey, opts, progress=prog)
        verdict = write_outputs(
            run_,
            out,
            blend=not args.no_blend and have_bpy(),
            report=not args.no_report,
            tolerance_mm=args.tolerance_mm,
            all_figures=args.all_figures,
        )
        if run_.result["summary"]["cameras_ok"]:
            from ..core.io import exports

            if args.export_opencv:
                exports.export_opencv_yaml(run_.result, args.export_opencv)
            if args.export_colmap:
                exports.export_colmap_text(run_.result, args.export_colmap)
        s = run_.result["summary"]
        failed_any |= s["cameras_failed"] > 0
        rms = f"{s['rms_px']:.3f} px RMS" if s["rms_px"] is not None else "no camera solved"
        if s.get("world_std_rms_mm") is not None:
            rms += f", predicted world error {s['world_std_rms_mm']:.1f} mm RMS at the dots"
        if verdict.floor_error_mm is not None:
            rms += f" (tolerance {verdict.tolerance.value_mm:.1f} mm)"
        if verdict.check_error_mm is not None:
            rms += f", check tiles {verdict.check_error_mm:.1f} mm RMS"
        print(
            f"{verdict.word} {path}: {s['cameras_ok']}/{s['cameras_ok'] + s['cameras_failed']} cameras calibrated "
            f"({s['solver']}), {rms}, {s['time_s']:.1f} s -> {out / 'result.json'}"
        )
        for r in verdict.reasons:
            stderr(f"  {verdict.word}: {r}")
        for a in verdict.actions[:8]:
            stderr(f"  to do: {a}")
        for c in run_.result["cameras"]:
            if c["status"] != "ok":
                stderr(f"  {c['name']}: failed: {c['error']}")
    return 1 if failed_any else 0


def write_outputs(
    run_,
    out: Path,
    *,
    blend: bool,
    report: bool = True,
    truth=None,
    predicted=None,
    site=None,
    planned=None,
    decorate=None,
    tolerance_mm: float | None = None,
    truth_errors=None,
    all_figures: bool = False,
):
    """result.json (with the verdict in its summary), undistorted photos, report.html and (with bpy)
    calibrated.blend. The report compares with the result.json already in ``out`` (a re-shoot),
    read before it is replaced. Returns the :class:`core.report.verdict.Verdict`."""
    from ..core.report.verdict import verdict_for_run

    previous = _previous_result(out / "result.json")
    if truth_errors is None and truth is not None:  # the demo: flags against the truth too
        from ..core.report import truth_errors_for

        truth_errors = truth_errors_for(run_, truth)
    verdict = verdict_for_run(run_, tolerance_mm, truth_errors=truth_errors or None)
    run_.result["summary"].update(verdict.to_summary())
    photos = write_undistorted_photos(run_, out)
    if blend:
        from ..bridge import result_scene

        result_scene.write_calibrated_blend(
            run_, out / "calibrated.blend", photos=photos, planned=planned, decorate=decorate
        )
    write_json(out / "result.json", run_.result)
    if report:
        from ..core.calib.joint import network_report_inputs
        from ..core.report import write_report

        write_report(
            out,
            run_.result,
            run=run_,
            network=network_report_inputs(run_),
            truth=truth,
            predicted=predicted,
            site=site,
            verdict=verdict,
            previous=previous,
            all_figures=all_figures,
        )
    return verdict


def _previous_result(path: Path) -> dict | None:
    """The result.json of an earlier run in the output folder, or None (missing or unreadable)."""
    if not path.is_file():
        return None
    from ..core.errors import DominoError
    from ..core.io.survey import load_result

    try:
        return load_result(path)
    except (DominoError, OSError, ValueError):
        return None


def write_undistorted_photos(run_, out: Path) -> dict:
    """{camera name: path} of the undistorted photos of the solved cameras that have a photo."""
    photos = {}
    for o in run_.cameras:
        if o.status != "ok" or not o.survey_camera.image_path:
            continue
        import cv2

        from ..core.detect.grid_finder import load_image
        from ..core.geometry.undistort import undistort_image
        from ..core.io.survey import atomic_write_bytes

        img = undistort_image(load_image(o.survey_camera.image_path), o.camera)
        ok, buf = cv2.imencode(".png", img)
        if ok:
            photos[o.name] = atomic_write_bytes(out / "undistorted" / f"{o.name}.png", buf.tobytes())
    return photos


def _run_from_blend(args: argparse.Namespace) -> int:
    """Calibrate the camera objects of a .blend that have a photo, saving DIR/calibrated.blend beside
    result.json (the opened file with calibrated cameras added; the original file is not touched)."""
    if not have_bpy():
        raise InputError("--from-blend needs Blender (run it with `blender -b -c domino` or the bpy venv)")
    import bpy

    from ..bridge import result_scene, scene_survey

    if args.from_blend:
        path = Path(args.from_blend)
        if not path.is_file():
            raise InputError(f"{args.from_blend}: file not found (check the path)")
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path.resolve()))
        except RuntimeError as exc:
            raise InputError(f"{args.from_blend}: Blender cannot open it ({exc}); is it a .blend file?") from None
    elif not bpy.data.filepath:
        raise InputError(
            "--from-blend without FILE needs a .blend open in Blender (blender -b FILE.blend -c domino ...)"
        )
    out = output_dir(args.out)
    scene = bpy.context.scene
    objs = [
        o
        for o in scene.objects
        if o.type == "CAMERA"
        and getattr(o, "domino", None) is not None
        and o.domino.photo_path
        and o.domino.role != "CALIBRATED_CAMERA"
    ]
    if not objs:
        raise InputError(
            f"{bpy.data.filepath or 'the open file'}: no camera has a photo set "
            "(set Photo and the grid in the Calibrate panel)"
        )
    survey = scene_survey.survey_from_objects(objs, scene)
    prog = None if args.quiet else progress_mod.stderr_progress("calibrate")
    opts = PipelineOptions(polarity=args.polarity, sigma_px=args.sigma_px, joint=not args.per_camera)
    run_ = calibrate_survey(survey, opts, progress=prog)
    result_scene.add_run_cameras(scene, run_, write_undistorted_photos(run_, out))
    if not args.no_blend:
        result_scene.save_blend_atomic(out / "calibrated.blend")
    write_json(out / "result.json", run_.result)
    s = run_.result["summary"]
    print(
        f"{bpy.data.filepath or 'open file'}: {s['cameras_ok']}/{s['cameras_ok'] + s['cameras_failed']} cameras "
        f"calibrated -> {out / 'result.json'}"
    )
    return 1 if s["cameras_failed"] else 0
