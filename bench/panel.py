"""Benchmark: the Blender panel as a user drives it, against the command line and against the panel of before.

Run: ``.venv/bin/python bench/panel.py [--seed S] [--md FILE] [--demo out/demo]`` (bpy venv; about 3 minutes
on 2 cores; ``--demo DIR`` also calibrates a demo run's Cycles photos from the panel)

1. **Calibrate from the panel.** The README's Quickstart on the embedded sample site, by the operators:
   Import Site, Plan Leapfrog with 6 survey tiles, the photos of the demo's truth (numpy renderer,
   ``core.sim.synthetic.render_step_photo``, as bench/sample_site.py) given by Assign Photos, the survey
   tiles moved to their measured poses, Calibrate All Cameras. Side by side in one run:

   - ``panel (joint)``: what the panel solves now (the survey it wrote into calibration/survey.json);
   - ``calibrate CLI``: ``calibrate calibration/survey.json`` (the same cameras are the target: max
     difference of every camera parameter);
   - ``panel before (per-camera)``: what *Calibrate Selected Cameras* solved before (each camera on its
     own planned grid, the placements ignored, the principal point held): the same survey with
     ``joint=False`` and without ``fit_principal_point``.

   Figures: cameras solved, world error at the dots against the truth (RMS over all dots, mm) beside
   the solver's predicted std, camera-centre error RMS (mm).

2. **A long job and the UI.** Plan Leapfrog's core half (plan + 6 survey tiles) run as the panel's
   button runs it (a worker thread; the main thread stands in for Blender's UI and ticks every 10 ms,
   as its event loop would draw and handle events) against the execute path (the main thread blocked
   for the whole job, what the UI did before): the longest main-thread stall, progress updates seen,
   and how long Esc takes to stop the job.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import sys
import tempfile
import time
import types

ROOT = pathlib.Path(__file__).resolve().parents[1]
_TMP = pathlib.Path(tempfile.mkdtemp(prefix="bench_panel_"))
for _k, _sub in (("HOME", "home"), ("BLENDER_USER_RESOURCES", "res"), ("BLENDER_USER_CONFIG", "res/config")):
    (_TMP / _sub).mkdir(parents=True, exist_ok=True)
    os.environ[_k] = str(_TMP / _sub)
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))

import bpy  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402

import domino_grid  # noqa: E402
from domino_grid.core.geometry.camera_model import TsaiCamera  # noqa: E402
from domino_grid.core.io.survey import load_survey, parse_survey  # noqa: E402
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey  # noqa: E402
from domino_grid.core.plan.site import load_site  # noqa: E402
from domino_grid.core.sim.demo import demo_scores, demo_truth  # noqa: E402
from domino_grid.core.sim.sample_site import write_sample_site  # noqa: E402
from domino_grid.core.sim.scoring import score_cameras  # noqa: E402
from domino_grid.core.sim.synthetic import render_step_photo  # noqa: E402


def _press(name: str, **props):
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region):
        return getattr(bpy.ops.domino, name)("INVOKE_DEFAULT", **props)


def _params(c: dict) -> np.ndarray:
    return np.concatenate(
        [[c["f_mm"], c["kappa1_per_mm2"], *c["principal_point_px"]], np.ravel(c["R_cam_world"]), c["t_cam_world_m"]]
    )


def calibrate_bench(work: pathlib.Path, seed: int) -> list[str]:
    from domino_grid.bridge import scene_site

    site_path = write_sample_site(work / "site")
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "site.blend"))
    assert _press("import_site", filepath=str(site_path)) == {"FINISHED"}
    bpy.context.scene.domino.survey_tiles = 6
    t0 = time.perf_counter()
    assert _press("plan_leapfrog") == {"FINISHED"}
    t_plan = time.perf_counter() - t0
    import json

    skeleton = json.loads((work / "domino_out" / "survey.json").read_text())
    plan = scene_site.stored_plan()
    site = load_site(site_path)
    s0 = parse_survey(skeleton, check_files=False, require_photos=False)
    truth = demo_truth(s0, {c.name: site.camera(c.name).to_camera() for c in s0.photos}, seed)
    by_id = {p.id: p for p in truth.placements}
    photos = work / "photos"
    photos.mkdir()
    for k, st in enumerate(plan["steps"]):
        for i, name in enumerate(st["cameras"]):
            img = render_step_photo(
                truth.cameras[name], [by_id[p] for p in st["placements"]], site.target,
                rng=np.random.default_rng([seed, k, i]), floor_seed=seed,
            )  # fmt: skip
            cv2.imwrite(str(photos / f"{name}.png"), img)
    assert _press("assign_photos", directory=str(photos)) == {"FINISHED"}
    measured = {p.id: p for p in truth.surveyed_placements if p.surveyed}
    scene = bpy.context.scene
    for o in scene_site.plan_tile_objects(scene):
        p = measured.get(scene_site.placement_of(scene, o).id)
        if p is not None:
            o.location.x, o.location.y = p.corner_m
            o.rotation_euler.z = np.radians(p.yaw_deg)
    bpy.context.view_layer.update()
    t0 = time.perf_counter()
    assert _press("calibrate_cameras", scope="ALL") == {"FINISHED"}
    t_cal = time.perf_counter() - t0
    calib = work / "domino_out" / "calibration"
    panel = json.loads((calib / "result.json").read_text())
    survey = load_survey(calib / "survey.json")
    cli = calibrate_survey(survey, PipelineOptions())
    # before: each camera on its own planned grid, the principal point held (the old panel survey had no option)
    old = json.loads((calib / "survey.json").read_text())
    old["cameras"] = [{k: v for k, v in c.items() if k != "fit_principal_point"} for c in old["cameras"]]
    before = calibrate_survey(parse_survey(old, path=str(calib / "survey.json")), PipelineOptions(joint=False))
    cli_by = {c["name"]: c for c in cli.result["cameras"]}
    diff = max(
        float(np.max(np.abs(_params(c) - _params(cli_by[c["name"]])) / np.maximum(1.0, np.abs(_params(c)))))
        for c in panel["cameras"]
        if c["status"] == "ok"
    )
    rows = []
    est = {c["name"]: TsaiCamera.from_dict(c) for c in panel["cameras"] if c["status"] == "ok"}
    sc = score_cameras(est, {n: {} for n in est}, truth.cameras, truth.dots_world_m)
    e_all = np.array([s.world_error_rms_mm for s in sc])
    c_all = np.array([s.centre_error_mm for s in sc])
    rows.append(
        f"| panel (joint), its result.json | {panel['summary']['cameras_ok']}/{len(panel['cameras'])} | "
        f"{panel['summary']['solver']} | {np.sqrt(np.mean(e_all**2)):.2f} | "
        f"{panel['summary'].get('world_std_rms_mm', float('nan')):.2f} | {np.sqrt(np.mean(c_all**2)):.1f} |"
    )
    for label, run_ in (("calibrate CLI", cli), ("panel before (per-camera)", before)):
        s = demo_scores(run_, truth)
        res = run_.result
        rows.append(
            f"| {label} | {res['summary']['cameras_ok']}/{len(res['cameras'])} | {res['summary']['solver']} | "
            f"{s['world_error_rms_mm']:.2f} | {s['world_std_rms_mm']:.2f} | {s['centre_error_rms_mm']:.1f} |"
        )
    out = [
        f"Quickstart on the sample site (seed {seed}): plan {t_plan:.1f} s, panel calibration {t_cal:.1f} s; "
        f"panel vs `calibrate` on the survey it wrote: max relative difference of any camera parameter {diff:.1e}",
        "",
        "| run | cameras | solver | world error RMS (mm) | predicted std RMS (mm) | centre error RMS (mm) |",
        "|---|---|---|---|---|---|",
        *rows,
    ]
    return out


def demo_bench(work: pathlib.Path, demo: pathlib.Path) -> list[str]:
    """The panel on the demo's own Cycles photos (``demo --out DIR``): the demo's site planned by the
    button, the demo's photos assigned, its survey tiles moved to the poses in its survey.json."""
    import json

    from domino_grid.bridge import scene_site
    from domino_grid.core.sim.demo import ASSETS_SITE

    demo_survey = json.loads((demo / "survey.json").read_text())
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(work / "demo_panel.blend"))
    assert _press("import_site", filepath=str(ASSETS_SITE)) == {"FINISHED"}
    bpy.context.scene.domino.survey_tiles = sum(
        1 for p in demo_survey["placements"] if p["surveyed"] and not p.get("check_only")
    )
    assert _press("plan_leapfrog", crew_sheets=False) == {"FINISHED"}
    skeleton = json.loads((work / "domino_out" / "survey.json").read_text())
    same_plan = [(p["id"], p["steps"], p["surveyed"]) for p in skeleton["placements"]] == [
        (p["id"], p["steps"], p["surveyed"] and not p.get("check_only")) for p in demo_survey["placements"]
    ] and [c["grid"] for c in skeleton["cameras"]] == [c["grid"] for c in demo_survey["cameras"]]
    assert _press("assign_photos", directory=str(demo / "photos")) == {"FINISHED"}
    measured = {p["id"]: p for p in demo_survey["placements"] if p["surveyed"]}
    scene = bpy.context.scene
    for o in scene_site.plan_tile_objects(scene):
        p = measured.get(scene_site.placement_of(scene, o).id)
        if p is not None:
            o.location.x, o.location.y = p["corner_m"]
            o.rotation_euler.z = np.radians(p["yaw_deg"])
            o.domino.check_tile = bool(p.get("check_only"))  # the demo's check tile, marked in the Tiles panel
    bpy.context.view_layer.update()
    t0 = time.perf_counter()
    assert _press("calibrate_cameras", scope="ALL") == {"FINISHED"}
    t_cal = time.perf_counter() - t0
    calib = work / "domino_out" / "calibration"
    panel = json.loads((calib / "result.json").read_text())
    cli = calibrate_survey(load_survey(calib / "survey.json"), PipelineOptions()).result
    own = json.loads((demo / "result.json").read_text())
    truth = json.loads((demo / "truth.json").read_text())["cameras"]

    def rel_diff(a, b):
        by = {c["name"]: c for c in b["cameras"]}
        return max(
            float(np.max(np.abs(_params(c) - _params(by[c["name"]])) / np.maximum(1.0, np.abs(_params(c)))))
            for c in a["cameras"]
            if c["status"] == "ok" and by.get(c["name"], {}).get("status") == "ok"
        )

    def centre_rms(res):
        e = [
            np.subtract(c["position_m"], truth[c["name"]]["position_m"]) for c in res["cameras"] if c["status"] == "ok"
        ]
        return 1000 * float(np.sqrt(np.mean(np.sum(np.square(e), axis=1))))

    return [
        f"The demo's Cycles photos ({demo}): the panel's plan is the demo's: {same_plan}; panel calibration "
        f"{t_cal:.1f} s, {panel['summary']['cameras_ok']}/{len(panel['cameras'])} cameras ({panel['summary']['solver']})",
        "",
        "| comparison | largest relative difference of a camera parameter | centre error RMS vs truth (mm) |",
        "|---|---|---|",
        f"| panel vs `calibrate` on the panel's survey | {rel_diff(panel, cli):.1e} | {centre_rms(panel):.1f} / {centre_rms(cli):.1f} |",
        f"| panel vs the demo's own result.json | {rel_diff(panel, own):.1e} | {centre_rms(panel):.1f} / {centre_rms(own):.1f} |",
    ]  # fmt: skip


def job_bench(work: pathlib.Path) -> list[str]:
    from domino_grid.bridge import scene_site
    from domino_grid.operators import _support

    bpy.ops.wm.read_homefile(use_empty=True)
    assert _press("import_site", filepath=str(write_sample_site(work / "site2"))) == {"FINISHED"}
    bpy.context.scene.domino.survey_tiles = 6
    cls = bpy.types.DOMINO_OT_plan_leapfrog
    fake = types.SimpleNamespace(order="auto", crew_sheets=False, report=lambda *a: None)
    inputs = cls.prepare(fake, bpy.context)
    inputs["out"] = None
    assert scene_site.site_from_scene(bpy.context.scene) is not None

    def run(threaded: bool, cancel_after_s: float | None = None):
        job = _support.Job(lambda p: cls.work(fake, inputs, p), "plan")
        seen, gaps = set(), []
        t0 = last = time.perf_counter()
        cancel_t = None
        if threaded:
            job.start()
            while not job.finished:
                time.sleep(0.01)  # the UI's event loop: draw, events, the modal timer
                now = time.perf_counter()
                gaps.append(now - last)
                last = now
                seen.add(job.state()[0])
                if cancel_after_s is not None and cancel_t is None and now - t0 > cancel_after_s:
                    job.cancel()
                    cancel_t = now
        else:
            job.run()
            gaps.append(time.perf_counter() - t0)
        total = time.perf_counter() - t0
        stop = (time.perf_counter() - cancel_t) if cancel_t is not None else None
        return total, max(gaps), float(np.percentile(gaps, 95)), len(seen), stop, job

    blocking = run(False)
    threaded = run(True)
    cancelled = run(True, cancel_after_s=3.0)
    late = run(True, cancel_after_s=0.5 * threaded[0])  # in the survey tiles' search: fewer progress calls
    return [
        "Plan Leapfrog (sample site, 6 survey tiles) and the UI:",
        "",
        "| run | job time (s) | longest main-thread stall (ms) | 95th pct stall (ms) | progress values seen | Esc to stopped (s) |",
        "|---|---|---|---|---|---|",
        f"| execute (before: the UI blocked) | {blocking[0]:.1f} | {1000 * blocking[1]:.0f} | {1000 * blocking[2]:.0f} | 0 | - |",
        f"| worker thread (the button now) | {threaded[0]:.1f} | {1000 * threaded[1]:.0f} | {1000 * threaded[2]:.0f} | {threaded[3]} | - |",
        f"| worker thread, Esc after 3 s | {cancelled[0]:.1f} | {1000 * cancelled[1]:.0f} | {1000 * cancelled[2]:.0f} | {cancelled[3]} | {cancelled[4]:.1f} |",
        f"| worker thread, Esc half-way | {late[0]:.1f} | {1000 * late[1]:.0f} | {1000 * late[2]:.0f} | {late[3]} | {late[4]:.1f} |",
    ]  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2001)
    ap.add_argument("--md", help="also write the tables to this markdown file")
    ap.add_argument(
        "--demo", metavar="DIR", help="also calibrate the photos of a demo run (demo --out DIR) from the panel"
    )
    args = ap.parse_args(argv)
    domino_grid.register()
    work = pathlib.Path(tempfile.mkdtemp(prefix="bench_panel_work_"))
    try:
        lines = calibrate_bench(work, args.seed) + [""] + job_bench(work)
        if args.demo:
            lines += [""] + demo_bench(work, pathlib.Path(args.demo).resolve())
    finally:
        shutil.rmtree(work, ignore_errors=True)
        shutil.rmtree(_TMP, ignore_errors=True)
    text = "\n".join(lines)
    print(text)
    if args.md:
        pathlib.Path(args.md).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
