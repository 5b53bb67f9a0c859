"""`calibrate SURVEY.json... --out DIR`: find the grids, solve every camera, write the results.

Writes ``DIR/result.json`` (docs/file_format.md domino-result/1), ``DIR/undistorted/<camera>.png`` (photos
with kappa1 removed; the file name is the camera name made safe, core.io.names, and each result
camera names its file in ``undistorted_photo``), ``DIR/report.html`` and, when bpy is importable,
``DIR/calibrated.blend`` with one calibrated camera per solved survey camera, its undistorted photo
as background. Several surveys in one call go to ``DIR/<survey file stem>/`` each (distinct even
for equal stems), with a summary line per survey.

Everything that needs no photo is checked first (flags, survey files, output and export paths, no
output over an input: core.io.outputs); the run holds a lock on DIR, writes into a staging folder
and puts its whole set in place at the end (an interrupted run leaves the previous set).
Exit 0 when every camera of every survey is solved, 1 when any failed (or the outputs cannot be
written), 2 for bad input; 130 when interrupted.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from ..core import progress as progress_mod
from ..core.errors import DominoError, InputError, OutputError
from ..core.io.names import FileNames
from ..core.io.outputs import (
    MANIFEST,
    RunOutputs,
    check_export_dir,
    check_export_file,
    check_no_overlap,
    check_output_dir,
    command_line,
    deferred_interrupts,
)
from ._common import have_bpy, import_bpy, number_flag, sigma_flag, stderr, stdout

NAME = "calibrate"
HELP = "find the dot grid in every photo of a survey and calibrate every camera (jointly with placements)"

#: What one survey's calibration writes at the top of its folder.
CALIBRATE_SET = ("result.json", "calibrated.blend", "report.html", "report.md", "report_files", "undistorted")
UNDISTORTED_DIR = "undistorted"
COLMAP_FILES = ("cameras.txt", "images.txt", "points3D.txt")
#: Write calibrated.blend in a forked child process while this one writes result.json and the report
#: (Linux, when bpy is not loaded yet: ``import bpy`` and the scene take ~2 s of one core, the report
#: as long; on 2 cores the .blend then costs no wall time). False: in this process, one after the other.
BLEND_IN_CHILD = True
#: ``--max-missing``'s default and limit (core.pipeline.PipelineOptions.max_missing, the grid finder's
#: GridFinderOptions.max_missing; kept here so that the parser needs no numpy import).
MAX_MISSING, MAX_MISSING_LIMIT = 2, 4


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
    parser.add_argument(
        "--sigma-px", type=float, help="dot localisation std in px, 0.001 to 100 (default: from the residuals)"
    )
    parser.add_argument(
        "--max-missing",
        type=int,
        metavar="N",
        help=f"a photo's grid may lack up to N dots, 0 to {MAX_MISSING_LIMIT} (cut by the photo's border or "
        f"hidden; the camera is solved from the others and says so in its warnings; default {MAX_MISSING}, "
        "with --from-blend the .blend's Missing Dots; 0: such a photo is refused)",
    )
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
    parser.add_argument(
        "--timing",
        action="store_true",
        help="print where the time went on stderr, one line 'timing {json}' per survey (seconds: read, "
        "per_camera, joint and its phases, result, verdict, photos, blend, result_json, report, blend_wait, total)",
    )


def _export_outputs(args: argparse.Namespace) -> list[tuple[str, str, bool]]:
    """Preflight of the export paths: (description, path, is_folder) of each file they write."""
    outs = []
    if args.export_opencv:
        p = check_export_file(args.export_opencv, flag="--export-opencv")
        outs.append(("--export-opencv", str(p), False))
    if args.export_colmap:
        d = check_export_dir(args.export_colmap, flag="--export-colmap", files=COLMAP_FILES)
        outs += [("--export-colmap", str(d / f), False) for f in COLMAP_FILES]
    return outs


def _check_exports_apart(exports: list[tuple[str, str, bool]], out_items: list[tuple[str, str, bool]]) -> None:
    """An export path may not be one of the run's own outputs (or lie in one of its folders)."""
    check_no_overlap([(f"{what} file", path) for what, path, _ in exports], out_items)
    seen: dict[str, str] = {}
    for what, path, _ in exports:
        key = str(Path(path).resolve())
        if key in seen:
            raise InputError(f"{what} and {seen[key]} both write {path}: give them different paths")
        seen[key] = what


def survey_inputs(paths, surveys) -> list[tuple[str, str]]:
    """(description, path) of every input file of the surveys: the files and their photos."""
    ins = []
    for path, s in zip(paths, surveys):
        ins.append(("survey", str(path)))
        for c in s.photos:
            if c.image_path:
                ins.append((f"photo of {c.name}", c.image_path))
    return ins


def run(args: argparse.Namespace) -> int:
    sigma = sigma_flag(args.sigma_px)
    if args.max_missing is not None and not (0 <= args.max_missing <= MAX_MISSING_LIMIT):
        raise InputError(
            f"--max-missing must be 0 to {MAX_MISSING_LIMIT} (dots a photo's grid may lack), got {args.max_missing}"
        )
    number_flag(args.tolerance_mm, "--tolerance-mm", positive=True, maximum=1e6, example="4")
    if args.from_blend is not None:
        if args.surveys:
            raise InputError("give survey files or --from-blend, not both")
        return _run_from_blend(args, sigma)
    if not args.surveys:
        raise InputError("give at least one SURVEY.json (or --from-blend FILE.blend)")
    if len(args.surveys) > 1 and (args.export_opencv or args.export_colmap):
        raise InputError("--export-opencv / --export-colmap take one survey at a time: calibrate them one by one")
    blend = not args.no_blend and have_bpy()
    out = check_output_dir(args.out, blend=blend)
    exports = _export_outputs(args)
    from ..core.io.survey import load_survey

    t_read = time.perf_counter()
    surveys = [load_survey(p) for p in args.surveys]  # all inputs validated before any work
    t_read = (time.perf_counter() - t_read) / len(surveys)
    if len(surveys) == 1:
        subdirs = [""]
        items = list(CALIBRATE_SET)
    else:  # DIR/<stem>/ each, distinct even when two files share a stem (a/survey.json, b/survey.json)
        names = FileNames(reserved=CALIBRATE_SET + (MANIFEST,))
        subdirs = [names.new(Path(p).stem) for p in args.surveys]
        items = subdirs
    inputs = survey_inputs(args.surveys, surveys)
    out_items = [(n, str(out / n), n in ("report_files", UNDISTORTED_DIR) or len(surveys) > 1) for n in items]
    out_items.append(("manifest", str(out / MANIFEST), False))
    check_no_overlap(inputs, out_items + exports)
    _check_exports_apart(exports, out_items)
    from ..core.pipeline import PipelineOptions, calibrate_survey  # (scipy, OpenCV: after the checks)

    max_missing = MAX_MISSING if args.max_missing is None else args.max_missing
    opts = PipelineOptions(polarity=args.polarity, sigma_px=sigma, joint=not args.per_camera, max_missing=max_missing)
    done = []
    with RunOutputs(out, kind=NAME, command=command_line(), known=items, inputs=inputs) as ro:
        for path, survey, sub in zip(args.surveys, surveys, subdirs):
            prog = None if args.quiet else progress_mod.stderr_progress(f"calibrate {Path(path).name}")
            t_survey = time.perf_counter()
            run_ = calibrate_survey(survey, opts, progress=prog)
            out_timing: dict[str, float] = {}
            verdict = write_outputs(
                run_,
                ro.staging / sub if sub else ro.staging,
                blend=blend,
                report=not args.no_report,
                tolerance_mm=args.tolerance_mm,
                all_figures=args.all_figures,
                previous_dir=out / sub if sub else out,
                timing=out_timing,
            )
            if args.timing:
                t = {"read": t_read, **run_.timing_s, **out_timing}
                t["total"] = t_read + time.perf_counter() - t_survey
                stderr("timing " + json.dumps(_rounded(t)))
            done.append((path, run_, verdict, Path(args.out) / sub if sub else Path(args.out)))
        ro.commit(then=lambda: _write_exports(args, done[0][1]) if exports else None)
    failed_any = False
    for path, run_, verdict, dest in done:
        failed_any |= print_summary(path, run_, dest / "result.json", verdict)
    return 1 if failed_any else 0


def _rounded(t: dict) -> dict:
    return {k: (_rounded(v) if isinstance(v, dict) else round(float(v), 3)) for k, v in t.items()}


def print_summary(label, run_, result_path, verdict=None) -> bool:
    """The summary line (stdout: the verdict first) and the verdict's reasons and actions, the
    warnings and the failed cameras (stderr); True if any camera failed."""
    s = run_.result["summary"]
    rms = f"{s['rms_px']:.3f} px RMS" if s["rms_px"] is not None else "no camera solved"
    if s.get("world_std_rms_mm") is not None:
        rms += f", predicted world error {s['world_std_rms_mm']:.1f} mm RMS at the dots"
    if verdict is not None and verdict.joint_dot_std_rms_mm is not None:
        rms += f" (tolerance {verdict.tolerance.value_mm:.1f} mm)"
    if verdict is not None and verdict.check_error_mm is not None:
        rms += f", check tiles {verdict.check_error_mm:.1f} mm RMS"
    solver = s["solver"]
    if s.get("joint_error"):
        solver += ", the joint solve was not used: see below"
    n_warn = len(s.get("warnings", []))
    if n_warn:
        solver += f", {n_warn} warning{'s' if n_warn > 1 else ''} below"
    word = f"{verdict.word} " if verdict is not None else ""
    stdout(
        f"{word}{label}: {s['cameras_ok']}/{s['cameras_ok'] + s['cameras_failed']} cameras calibrated "
        f"({solver}), {rms}, {s['time_s']:.1f} s -> {result_path}"
    )
    if verdict is not None:
        for r in verdict.reasons:
            stderr(f"  {verdict.word}: {r}")
        for a in verdict.actions[:8]:
            stderr(f"  to do: {a}")
    if s.get("joint_error"):
        stderr(f"  warning: {s['joint_error']}")
    for w in s.get("warnings", []):
        stderr(f"  warning: {w}")
    for c in run_.result["cameras"]:
        if c["status"] != "ok":
            stderr(f"  {c['name']}: failed: {c['error']}")
    return s["cameras_failed"] > 0


def _write_exports(args: argparse.Namespace, run_) -> None:
    if not run_.result["summary"]["cameras_ok"]:
        return
    from ..core.io import exports
    from ..core.io.outputs import write_error

    for path, fn in (
        (args.export_opencv, exports.export_opencv_yaml),
        (args.export_colmap, exports.export_colmap_text),
    ):
        if not path:
            continue
        try:
            fn(run_.result, path)
        except OSError as exc:
            raise write_error(exc, path) from None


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
    tolerance_given_by: str = "--tolerance-mm",
    truth_errors=None,
    all_figures: bool = False,
    previous_dir: Path | None = None,
    timing: dict | None = None,
):
    """result.json (with the verdict in its summary), undistorted photos, report.html and (with bpy)
    calibrated.blend, into ``out`` (the run's staging folder). The report compares with the
    result.json already in ``previous_dir`` (default ``out``: a re-shoot). Returns the
    :class:`core.report.verdict.Verdict`.

    ``timing``: a dict that receives the seconds each output took (``verdict``, ``photos``,
    ``blend``, ``result_json``, ``report``; with the .blend written by a child process
    (:data:`BLEND_IN_CHILD`) ``blend`` is the child's time, beside the report, and ``blend_wait``
    the time this process waited for it after the report)."""
    from ..core.io.survey import write_json
    from ..core.report.verdict import verdict_for_run

    timing = {} if timing is None else timing
    t_lap = [time.perf_counter()]

    def lap(name: str) -> None:
        now = time.perf_counter()
        timing[name] = now - t_lap[0]
        t_lap[0] = now

    previous = _previous_result((previous_dir if previous_dir is not None else out) / "result.json")
    if truth_errors is None and truth is not None:  # the demo: flags against the truth too
        from ..core.report import truth_errors_for

        truth_errors = truth_errors_for(run_, truth)
    verdict = verdict_for_run(
        run_, tolerance_mm, truth_errors=truth_errors or None, tolerance_given_by=tolerance_given_by
    )
    run_.result["summary"].update(verdict.to_summary())
    out.mkdir(parents=True, exist_ok=True)
    lap("verdict")
    photos = write_undistorted_photos(run_, out)
    lap("photos")
    child = None
    if blend:

        def write_blend() -> None:
            _write_blend(run_, out / "calibrated.blend", photos=photos, planned=planned, decorate=decorate)

        try:
            child = _BlendChild(write_blend) if _blend_in_child() else None
        except OSError:  # no fork (process limit, memory): in this process
            child = None
        if child is None:
            write_blend()
            lap("blend")
    try:
        write_json(out / "result.json", run_.result)
        lap("result_json")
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
            lap("report")
        if child is not None:
            timing["blend"] = child.wait()
            lap("blend_wait")
    finally:
        if child is not None:
            child.kill()
    return verdict


def _write_blend(run_, path: Path, *, photos: dict, planned, decorate) -> None:
    """calibrated.blend of a pipeline run (bridge.result_scene), Blender's failure as OutputError."""
    # Blender runs Python of its own while it loads and saves (start-up scripts, handlers) and
    # prints and swallows any exception there, a KeyboardInterrupt too: Ctrl-C is held back
    # for this step and takes effect right after it.
    with deferred_interrupts():
        import_bpy()
        from ..bridge import result_scene

        try:
            result_scene.write_calibrated_blend(run_, path, photos=photos, planned=planned, decorate=decorate)
        except RuntimeError as exc:  # bpy.ops reports a failed save as RuntimeError
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else "Blender error"
            raise OutputError(f"Blender could not write {path}: {first}") from None


def _blend_in_child() -> bool:
    return BLEND_IN_CHILD and sys.platform.startswith("linux") and hasattr(os, "fork") and "bpy" not in sys.modules


class _BlendChild:
    """``fn()`` (the .blend writing) in a forked child process; :meth:`wait` returns its seconds or
    raises what it raised (an :class:`OutputError` with Blender's message; KeyboardInterrupt), and
    :meth:`kill` ends a child not waited for (the run failed meanwhile: its staging folder goes)."""

    def __init__(self, fn) -> None:
        import warnings

        r, w = os.pipe()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()  # else the child's exit would write the parent's buffered output again
        try:
            with warnings.catch_warnings():
                # Python warns that fork() in a process with threads may deadlock the child: the
                # threads are numpy's BLAS workers, idle here (OpenBLAS re-initialises in a child)
                warnings.simplefilter("ignore", DeprecationWarning)
                pid = os.fork()
        except OSError:
            os.close(r)
            os.close(w)
            raise
        if pid == 0:  # the child: never returns
            os.close(r)
            code, msg, t0 = 1, {}, time.perf_counter()
            try:
                fn()
                code, msg = 0, {"seconds": time.perf_counter() - t0}
            except KeyboardInterrupt:
                code, msg = 130, {"interrupted": True}
            except DominoError as exc:
                msg = {"error": str(exc)}
            except BaseException as exc:  # a bug: its traceback goes to the parent
                import traceback

                msg = {"bug": "".join(traceback.format_exception(exc))}
            finally:
                try:
                    for stream in (sys.stdout, sys.stderr):
                        stream.flush()
                    os.write(w, json.dumps(msg).encode())
                finally:
                    os._exit(code)
        os.close(w)
        self.pid, self._fd = pid, r

    def wait(self) -> float:
        chunks = []
        while chunk := os.read(self._fd, 65536):
            chunks.append(chunk)
        os.close(self._fd)
        _, status = os.waitpid(self.pid, 0)
        self.pid = None
        msg = json.loads(b"".join(chunks) or b"{}")
        if "seconds" in msg and os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
            return float(msg["seconds"])
        if msg.get("interrupted"):
            raise KeyboardInterrupt
        if "error" in msg:
            raise OutputError(msg["error"])
        if "bug" in msg:
            raise RuntimeError("writing calibrated.blend failed:\n" + msg["bug"])
        how = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else f"exit {os.WEXITSTATUS(status)}"
        raise OutputError(f"Blender stopped ({how}) while writing calibrated.blend: run again, or add --no-blend")

    def kill(self) -> None:
        if self.pid is None:
            return
        import signal

        try:
            os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
        except OSError:
            pass
        os.close(self._fd)
        self.pid = None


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


def undistorted_photos(result: dict, folder: Path) -> dict:
    """{camera name: path in ``folder``} of the undistorted photos a result names (and ``folder`` holds)."""
    photos = {c["name"]: folder / c["undistorted_photo"] for c in result["cameras"] if c.get("undistorted_photo")}
    return {n: p for n, p in photos.items() if p.is_file()}


def write_undistorted_photos(run_, out: Path) -> dict:
    """{camera name: path} of the undistorted photos of the solved cameras that have a photo.

    File names come from :class:`core.io.names.FileNames` (a camera named ``../../x`` or ``CON``
    is written as ``undistorted/x.png`` / ``undistorted/_CON.png``, never outside ``out``); each
    result camera gets ``undistorted_photo``, its file relative to ``out``."""
    import cv2

    from ..core.geometry.undistort import undistort_image
    from ..core.io.images import ImageError, encode_png, load_image
    from ..core.io.survey import atomic_write_bytes

    names = FileNames()
    entries = {c["name"]: c for c in run_.result["cameras"]}
    photos = {}
    for o in run_.photos:
        if o.status != "ok" or not o.survey_photo.image_path:
            continue
        rel = f"{UNDISTORTED_DIR}/{names.file(o.name, '.png')}"
        try:
            data = encode_png(undistort_image(load_image(o.survey_photo.image_path), o.camera), what=rel)
        except (ImageError, cv2.error, ValueError) as exc:
            entries[o.name].setdefault("warnings", []).append(f"no undistorted photo: {exc}")
            continue
        photos[o.name] = atomic_write_bytes(out / rel, data)
        entries[o.name]["undistorted_photo"] = rel
    return photos


def _run_from_blend(args: argparse.Namespace, sigma: float | None) -> int:
    """Calibrate the camera objects of a .blend that have a photo, saving DIR/calibrated.blend beside
    result.json (the opened file with calibrated cameras added; the original file is not touched)."""
    if not have_bpy():
        raise InputError("--from-blend needs Blender (run it with `blender -b -c domino` or the bpy venv)")
    out = check_output_dir(args.out, blend=not args.no_blend)
    exports = _export_outputs(args)
    if args.from_blend:
        path = Path(args.from_blend)
        if not path.is_file():
            raise InputError(f"{args.from_blend}: file not found (check the path)")
    with deferred_interrupts():
        bpy = import_bpy()

        from ..bridge import result_scene, scene_survey

        if args.from_blend:
            try:
                bpy.ops.wm.open_mainfile(filepath=str(path.resolve()))
            except RuntimeError as exc:
                raise InputError(f"{args.from_blend}: Blender cannot open it ({exc}); is it a .blend file?") from None
        elif not bpy.data.filepath:
            raise InputError(
                "--from-blend without FILE needs a .blend open in Blender (blender -b FILE.blend -c domino ...)"
            )
    scene = bpy.context.scene
    # the cameras the panel's Calibrate takes photos of: a Photo of their own or on a further photo
    objs = [o for o in scene_survey.photo_cameras(scene) if scene_survey.has_photo(o)]
    if not objs:
        raise InputError(
            f"{bpy.data.filepath or 'the open file'}: no camera has a photo set "
            "(set Photo and the grid in the Calibrate panel)"
        )
    from ..core.pipeline import calibrate_survey

    if args.per_camera:  # as the panel with Joint Solve off (Principal Point Auto holds it; calibrated.blend says so)
        scene.domino.joint_solve = False
    # the panel's report lines on its survey (e.g. a Principal Point option overriding a camera's own choice)
    survey = scene_survey.survey_from_objects(objs, scene, on_note=lambda n: stderr(f"note: {n}"))
    inputs = [("open .blend", bpy.data.filepath)] + [
        (f"photo of {c.name}", c.image_path) for c in survey.photos if c.image_path
    ]
    out_items = [(n, str(out / n), n in ("report_files", UNDISTORTED_DIR)) for n in CALIBRATE_SET]
    check_no_overlap(inputs, out_items + exports)
    _check_exports_apart(exports, out_items)
    prog = None if args.quiet else progress_mod.stderr_progress("calibrate")
    # as the panel solves it: its Missing Dots, Joint Solve, Dot Std and Tolerance, unless the command
    # line gives --max-missing, --per-camera, --sigma-px or --tolerance-mm
    opts, tolerance_mm, tolerance_by = scene_survey.calibration_options(
        scene,
        polarity=args.polarity,
        sigma_px=sigma,
        per_camera=args.per_camera,
        max_missing=args.max_missing,
        tolerance_mm=args.tolerance_mm,
    )
    with RunOutputs(out, kind=NAME, command=command_line(), known=CALIBRATE_SET, inputs=inputs) as ro:
        run_ = calibrate_survey(survey, opts, progress=prog)
        # what the panel's Calibrate writes (result.json with the verdict, the undistorted photos,
        # report.html), then the opened scene with the calibrated cameras as calibrated.blend
        verdict = write_outputs(
            run_,
            ro.staging,
            blend=False,
            report=not args.no_report,
            tolerance_mm=tolerance_mm,
            tolerance_given_by=tolerance_by,
            all_figures=args.all_figures,
            previous_dir=out,
        )
        with deferred_interrupts():
            result_scene.add_run_cameras(scene, run_, undistorted_photos(run_.result, ro.staging))
            if not args.no_blend:
                try:
                    result_scene.save_blend_atomic(ro.staging / "calibrated.blend")
                except RuntimeError as exc:
                    raise OutputError(f"Blender could not write {out / 'calibrated.blend'}: {exc}") from None
        ro.commit(then=lambda: _write_exports(args, run_) if exports else None)
    return 1 if print_summary(bpy.data.filepath or "open file", run_, out / "result.json", verdict) else 0
