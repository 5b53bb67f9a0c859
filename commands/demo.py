"""`demo --out DIR`: the whole pipeline on the embedded sample site.

plan the site -> render one photo per camera with Cycles (tiles of its step as really laid,
realistic boards and floor, lighting, sensor noise, kappa1 distortion) -> find grids -> joint
calibration -> compare with the known truth -> ``DIR/result.json``, ``DIR/calibrated.blend``
(calibrated cameras named as in result.json, planned ones ``<name>.planned``), ``DIR/report.html``.
Also ``DIR/plan/`` (plan, crew sheets), ``DIR/photos/``, ``DIR/survey.json``, ``DIR/truth.json``.
Needs bpy (run it with .venv/bin/python or `blender -b -c domino demo`). Re-runs replace the previous set (written into a staging folder, put in place at the end).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from ..core import progress as progress_mod
from ..core.errors import InputError
from ._common import have_bpy, import_bpy, stderr, stdout

NAME = "demo"
HELP = "run the whole pipeline on the embedded sample site (plan, render, find, calibrate, report)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--cameras", type=int, default=None, metavar="N", help="only the first N cameras (quick)")
    parser.add_argument("--samples", type=int, default=16, help="Cycles samples per pixel (default 16)")
    parser.add_argument("--seed", type=int, default=None, help="truth and noise seed (default: fixed)")
    parser.add_argument("--no-blend", action="store_true", help="do not write calibrated.blend")


def run(args: argparse.Namespace) -> int:
    if not have_bpy():
        raise InputError(
            "demo renders photos with Blender: run it with the bpy venv (.venv/bin/python -m "
            "domino_grid demo) or inside Blender (blender -b -c domino demo)"
        )
    if args.cameras is not None and args.cameras < 1:
        raise InputError(f"--cameras must be at least 1, got {args.cameras}")
    if not 1 <= args.samples <= 4096:
        raise InputError(f"must be between 1 and 4096 samples per pixel, got {args.samples}", field="--samples")
    if args.seed is not None and not 0 <= args.seed < 2**31:
        raise InputError(f"must be between 0 and 2147483647, got {args.seed}", field="--seed")
    from ..core.io.outputs import RunOutputs, check_output_dir, command_line
    from .calibrate import CALIBRATE_SET

    out_dir = check_output_dir(args.out, blend=not args.no_blend)
    with RunOutputs(out_dir, kind=NAME, command=command_line(), known=DEMO_SET + CALIBRATE_SET) as ro:
        code, report = _run(args, ro.staging)
        ro.commit()
    report()  # the summary, once the set is in place
    return code


#: What the demo writes at the top of its folder (besides calibrate's set).
DEMO_SET = ("plan", "photos", "survey.json", "truth.json")


def _run(args: argparse.Namespace, out):
    """Everything into ``out`` (the staging folder); returns (exit code, a function printing the summary)."""
    from ..core.io.outputs import deferred_interrupts

    with deferred_interrupts():  # Blender swallows a KeyboardInterrupt raised inside its own Python
        import_bpy()
    import bpy

    from ..bridge import inspect_scene, render, scene_plan
    from ..core.io.plan import write_plan_outputs
    from ..core.io.survey import load_survey, placement_to_dict, write_json
    from ..core.pipeline import calibrate_survey
    from ..core.sim.demo import DEMO_SEED, demo_scores, demo_site, plan_demo, survey_with_photos
    from .calibrate import write_outputs

    t0 = time.perf_counter()
    seed = DEMO_SEED if args.seed is None else args.seed
    prog = progress_mod.stderr_progress("demo")
    stages = 6

    prog(0, stages, "planning the sample site")
    site = demo_site(args.cameras)
    dp = plan_demo(site, seed)
    write_plan_outputs(site, dp.plan, out / "plan")

    prog(1, stages, f"rendering {len(dp.plan.cameras)} photos with Cycles ({args.samples} spp)")
    with deferred_interrupts():
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        scene_plan.build_site(
            scene,
            floor_polygon_m=dp.site.floor_m,
            walls_m=dp.site.walls_m.tolist(),
            wall_height_m=dp.site.wall_height_m,
            target=dp.site.target,
        )
    true_by_id = {p.id: p for p in dp.truth.placements}
    photos_rel = {}
    n_done = 0
    for st in dp.plan.steps:
        if not st.cameras:
            continue
        tiles = scene_plan.build_tiles(scene, [true_by_id[pid] for pid in st.placements], dp.site.target)
        for name in st.cameras:
            rel = f"photos/{name}.png"
            with deferred_interrupts():  # Ctrl-C takes effect after this photo
                render.render_photo(
                    scene,
                    dp.truth.cameras[name],
                    str(out / rel),
                    samples=args.samples,
                    seed=seed + n_done,
                    lighting_seed=seed,
                )
            photos_rel[name] = rel
            n_done += 1
            prog(1, stages, f"  {name} (step {st.step}) rendered, {n_done}/{len(dp.plan.cameras)}")
        for obj in tiles:
            bpy.data.objects.remove(obj, do_unlink=True)

    prog(2, stages, "finding grids and calibrating (per-camera Tsai, then joint)")
    write_json(out / "survey.json", survey_with_photos(dp.skeleton, photos_rel, dp.truth))
    write_json(
        out / "truth.json",
        {
            "format": "domino-truth/1",
            "cameras": {n: c.to_dict() for n, c in dp.truth.cameras.items()},
            "placements": [placement_to_dict(p) for p in dp.truth.placements],
        },
    )
    survey = load_survey(out / "survey.json")
    run_ = calibrate_survey(survey, progress=None)

    prog(3, stages, "comparing with the truth")
    scores = demo_scores(run_, dp.truth)
    run_.result["summary"]["truth"] = {k: v for k, v in scores.items() if k != "cameras"}

    prog(4, stages, "writing result.json, report.html and calibrated.blend")
    truth_in = {
        "cameras": dp.truth.cameras,
        "points_world_m": dp.truth.dots_world_m,
        "placements": list(dp.truth.placements),
    }

    def decorate(scene_):
        inspect_scene.add_site(scene_, dp.site)
        inspect_scene.add_backprojected_dots(scene_, run_)
        inspect_scene.add_footprints(scene_, {o.name: o.camera for o in run_.photos if o.status == "ok"}, dp.site)

    verdict = write_outputs(
        run_,
        out,
        blend=not args.no_blend,
        truth=truth_in,
        site=dp.site,
        planned=dp.planned_cameras,
        decorate=decorate,
        previous_dir=Path(args.out),
    )
    prog(stages, stages, "done")
    s = run_.result["summary"]
    line = (
        f"demo: {s['cameras_ok']}/{s['cameras_ok'] + s['cameras_failed']} cameras calibrated ({s['solver']}), "
        f"{s['rms_px']:.3f} px RMS"
        if s["rms_px"] is not None
        else "demo: no camera calibrated"
    )
    if scores.get("n_ok"):
        line += (
            f"; world error {scores['world_error_mean_mm']:.1f} mm mean, {scores['world_error_max_mm']:.1f} mm max, "
            f"{scores['world_error_rms_mm']:.1f} mm RMS vs predicted std {scores['world_std_rms_mm']:.1f} mm "
            f"(ratio {scores['world_achieved_over_predicted']:.2f}); camera centres "
            f"{scores['centre_error_rms_mm']:.1f} mm RMS vs predicted std {scores['centre_std_rms_mm']:.1f} mm "
            f"(ratio {scores['achieved_over_predicted']:.2f})"
        )

    def report() -> None:
        stdout(f"{verdict.word} {line}; {time.perf_counter() - t0:.0f} s -> {args.out}")
        for w in s.get("warnings", []):
            stderr(f"  warning: {w}")
        for c in run_.result["cameras"]:
            if c["status"] != "ok":
                stderr(f"  {c['name']}: failed: {c['error']}")

    return (0 if s["cameras_failed"] == 0 else 1), report
