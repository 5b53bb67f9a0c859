"""Benchmark: the demo's sample site over many truth draws (joint vs per-camera Tsai, predicted vs achieved).

Run: ``.venv/bin/python bench/sample_site.py [--seeds N] [--first-seed S] [--md FILE]``

The site is the embedded sample site (``assets/sample_site``: two rooms and a hallway, about
11.5 x 14.5 m, 12 cameras, 8-10 dotted tiles plus blanks leapfrogged through the doorways), planned
once by ``core.plan.leapfrog``, in three variants: the plan as is (an open chain: the world frame is the
first tile) and with the 4 or 6 survey tiles ``plan --survey-tiles N`` recommends (6: the demo's
plan), their poses measured by the crew to 2 mm / 0.1 deg. For every seed a new truth is drawn
exactly as the demo draws it (``core.sim.demo.demo_truth``: tiles laid off by 1.2 mm / 0.05 deg per
adjoinment, cameras mounted off the plan, real lenses with f, kappa1 and principal point off
nominal); one photo per camera is
rendered with the numpy renderer (``core.sim.synthetic.render_step_photo``: textured floor, blur,
noise, the true kappa1); the photos go through the whole pipeline (grid finder, correspondences,
Tsai, joint solve) as ``calibrate`` runs it, side by side in one run:

- ``joint``: ``calibrate_survey`` (per-camera Tsai as the initial guess, then the joint solve),
  principal point held at the image centre on every camera;
- ``joint+pp``: the same with ``fit_principal_point`` on every camera (the solver's 20 px prior; what
  the demo does);
- ``tsai``: per-camera Tsai on the NOMINAL placements (Olsen & Hoover's method; ``joint=False``);
- ``joint as planned``, where the plan's survey skeleton fits some
  camera's principal point itself (``plan --close-loop``: the loop cameras'): the survey as planned.

With ``--plans fixed`` (issue 11's experiment): every camera is fixed and photographs EVERY further
step in which it sees a complete grid (``PlanOptions(all_extra_photos=True)``, ``plan
--all-extra-photos``), the open chain (no survey tile); the same draw and photos are also solved
without the extra photos (``joint, main photos only``: the open chain pairwise) and with them but
without ``fixed_pose``. ``--ml`` adds the exact maximum-likelihood optimum of the joint problem on the
SAME detected dots (bench/exact_ml.py, independent code; principal point held, as ``joint``), with
and without the extra photos.

The world error is scored on the cameras' MAIN photos only (the dots of the camera's own step), so
that plans with and without extra photos are scored on the same dots.

Figures per method, over the seeds: world error (the TRUE dots projected through the TRUE camera,
back-projected through the estimated one, against the true positions; RMS over all dots of all
cameras), the solver's predicted std of that error (propagated from each camera's covariance),
their ratio per seed, the camera-centre error and the RMS of the per-axis normalised centre errors
(error / predicted std; 1 when the covariance is right).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
if str(ROOT.parent) not in sys.path:
    sys.path.insert(0, str(ROOT.parent))

from domino_grid.core.geometry.camera_model import TsaiCamera  # noqa: E402
from domino_grid.core.io.plan import survey_skeleton  # noqa: E402
from domino_grid.core.io.survey import parse_survey, write_json  # noqa: E402
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey  # noqa: E402
from domino_grid.core.plan.leapfrog import PlanOptions, plan_site  # noqa: E402
from domino_grid.core.plan.survey_points import plan_with_survey_points  # noqa: E402
from domino_grid.core.sim.demo import demo_scores, demo_site, demo_truth, numpy_photos, survey_with_photos  # noqa: E402
from domino_grid.core.sim.scoring import score_cameras  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from exact_ml import ExactML  # noqa: E402

METHODS = ("joint", "joint+pp", "tsai")


def _photos(plan, survey0, truth, target, folder: pathlib.Path, seed: int) -> dict:
    if not any(c.fixed_pose for c in survey0.photos):
        return numpy_photos(plan, truth, target, folder, seed)
    # fixed cameras' extra photos <camera>.sNN: one photo per survey entry, each in its own step
    import cv2

    from domino_grid.core.sim.synthetic import render_step_photo

    true_by_id = {p.id: p for p in truth.placements}
    rel = {}
    for k, c in enumerate(survey0.photos):
        on_floor = [true_by_id[pid] for pid in plan.steps[c.step].placements]
        img = render_step_photo(
            truth.cameras[c.name], on_floor, target, rng=np.random.default_rng([seed, c.step, k]), floor_seed=seed
        )
        rel[c.name] = f"photos/{c.name}.png"
        (folder / "photos").mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(folder / rel[c.name]), img)
    return rel


def _normalised_centre_rms(run_, truth) -> float:
    z = []
    for o in run_.photos:
        if o.status != "ok" or "position_m" not in o.std or o.name not in truth.cameras:
            continue
        e = o.camera.position_m - truth.cameras[o.name].position_m
        z.extend(e / np.asarray(o.std["position_m"], float))
    return float(np.sqrt(np.mean(np.square(z)))) if z else float("nan")


def _is_extra(c: dict) -> bool:
    return bool(c.get("camera_id")) and c["camera_id"] != c["name"]


def _main_only(data: dict) -> dict:
    """The survey without the extra photos (the main photo of each camera, no ``fixed_pose``)."""
    cams = [{k: v for k, v in c.items() if k not in ("camera_id", "fixed_pose")} for c in data["cameras"]]
    return dict(data, cameras=[c for c, c0 in zip(cams, data["cameras"]) if not _is_extra(c0)])


def _ml_scores(data: dict, run_, truth_main) -> dict:
    """The exact ML optimum (bench/exact_ml.py) on the dots ``run_`` detected, scored like ``demo_scores``."""
    corr = {o.name: o.correspondences for o in run_.photos if o.status == "ok" and o.correspondences is not None}
    cams = []
    for c in data["cameras"]:
        k = corr.get(c["name"])
        if k is None:
            continue
        rows, cols = c["grid"]["rows"], c["grid"]["cols"]
        uv = np.full((rows * cols, 2), np.nan)  # the survey grid's order (r, c), as the pipeline matched it
        rc = np.asarray(k.grid_rc, int)
        uv[rc[:, 0] * cols + rc[:, 1]] = k.points_px
        cams.append(dict({q: v for q, v in c.items() if q != "image"}, points_px=uv.tolist()))
    survey = dict(data, cameras=cams)
    sigma = float(getattr(run_.network, "sigma_px", None) or 0.1)
    t0 = time.perf_counter()
    ml = ExactML(survey, sigma)
    ex = ml.solve()
    est = {n: TsaiCamera(sx=1.0, **c) for n, c in ml.photo_cameras(ex["x"]).items()}
    sc = score_cameras(est, {}, truth_main.cameras, truth_main.dots_world_m)
    w = np.array([s.world_error_rms_mm for s in sc])
    c = np.array([s.centre_error_mm for s in sc])
    return {
        "n_ok": len(sc),
        "world_rms_mm": float(np.sqrt(np.nanmean(w**2))) if len(w) else np.nan,
        "world_std_mm": np.nan,
        "world_ratio": np.nan,
        "centre_rms_mm": float(np.sqrt(np.mean(c**2))) if len(c) else np.nan,
        "centre_z_rms": np.nan,
        "rms_px": np.nan,
        "time_s": time.perf_counter() - t0,
        "converged": bool(ex["converged"]),
        "dcost": _dcost(ml, ex, run_.result),
    }


def _dcost(ml, ex, result) -> float:
    """The pipeline's answer priced with the exact ML cost, minus the optimum (chi^2 units; nan: not priced)."""
    try:
        return float(ml.cost(ml.x_from_result(result)) - ex["cost"])
    except (KeyError, ValueError, TypeError):
        return float("nan")


def run_seed(site, plan, skeleton, survey0, planned, seed: int, *, ml: bool = False, methods=None) -> dict:
    """Draw the truth, render, calibrate with every method; figures per method (main photos' dots)."""
    import dataclasses

    truth_all = demo_truth(survey0, planned, seed)
    main_names = {c["name"] for c in skeleton["cameras"] if not _is_extra(c)}
    truth = dataclasses.replace(
        truth_all,
        cameras={k: v for k, v in truth_all.cameras.items() if k in main_names},
        dots_world_m={k: v for k, v in truth_all.dots_world_m.items() if k in main_names},
    )
    out = {}
    with tempfile.TemporaryDirectory(prefix="domino_bench_") as tmp:
        folder = pathlib.Path(tmp)
        t0 = time.perf_counter()
        rel = _photos(plan, survey0, truth_all, site.target, folder, seed)
        t_render = time.perf_counter() - t0
        planned_ = survey_with_photos(skeleton, rel, truth, fit_principal_point=False)  # as the plan says
        # principal point held on every camera (a loop plan's skeleton fits its loop camera's: `joint` then)
        base = dict(
            planned_, cameras=[{k: v for k, v in c.items() if k != "fit_principal_point"} for c in planned_["cameras"]]
        )
        with_pp = survey_with_photos(skeleton, rel, truth, fit_principal_point=True)
        runs = [
            ("joint", base, PipelineOptions()),
            ("joint+pp", with_pp, PipelineOptions()),
            ("tsai", base, PipelineOptions(joint=False)),
        ]
        if planned_ != base:
            runs.append(("joint as planned", planned_, PipelineOptions()))
        if any(_is_extra(c) for c in base["cameras"]):
            # the same draw and photos without the extra photos; and what fixed_pose itself is worth
            loose = dict(base, cameras=[{k: v for k, v in c.items() if k != "fixed_pose"} for c in base["cameras"]])
            runs += [
                ("joint, main photos only", _main_only(base), PipelineOptions()),
                ("joint+pp, main photos only", _main_only(with_pp), PipelineOptions()),
                ("joint, not fixed", loose, PipelineOptions()),
            ]
        runs = [r for r in runs if methods is None or r[0] in methods]
        for method, data, opts in runs:
            write_json(folder / "survey.json", data)
            survey = parse_survey(data, path=str(folder / "survey.json"))
            t0 = time.perf_counter()
            run_ = calibrate_survey(survey, opts)
            sc = demo_scores(run_, truth)
            out[method] = {
                "n_ok": sc["n_ok"],
                "world_rms_mm": sc.get("world_error_rms_mm", np.nan),
                "world_std_mm": sc.get("world_std_rms_mm", np.nan),
                "world_ratio": sc.get("world_achieved_over_predicted", np.nan),
                "centre_rms_mm": sc.get("centre_error_rms_mm", np.nan),
                "centre_std_mm": sc.get("centre_std_rms_mm", np.nan),
                "centre_z_rms": _normalised_centre_rms(run_, truth),
                "rms_px": run_.result["summary"]["rms_px"],
                "time_s": time.perf_counter() - t0,
            }
            has_surveyed = any(p.get("surveyed") for p in data["placements"])
            if ml and not has_surveyed and method in ("joint", "joint, main photos only"):
                out["ML" + method[len("joint") :]] = _ml_scores(data, run_, truth)
    out["render_s"] = t_render
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12, help="number of truth draws (default 12)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--md", default=None, help="write the tables as Markdown to this file")
    ap.add_argument(
        "--plans",
        default="open,4,6",
        help="variants, comma separated: open (open chain), 4, 6 (surveyed tiles), fixed (the open chain, every "
        "camera fixed, with an extra photo <camera>.sNN in every further step where it sees a complete grid), "
        "loop (the same, the plan closing the loop: plan_site(close_loop=True), the first step's camera "
        "photographs the chain's end; default open,4,6)",
    )
    ap.add_argument(
        "--ml", action="store_true", help="also the exact ML optimum (bench/exact_ml.py) of the open-chain variants"
    )
    ap.add_argument(
        "--methods",
        default=None,
        help="methods to run, separated by ';' (default all: joint, joint+pp, tsai and, with extra photos, "
        "'joint, main photos only', 'joint+pp, main photos only', 'joint, not fixed'); tsai is always run",
    )
    args = ap.parse_args(argv)
    methods = None if args.methods is None else {m.strip() for m in args.methods.split(";")} | {"tsai"}

    t_all = time.perf_counter()
    site = demo_site()
    plan0 = plan_site(site, PlanOptions(extra_photos=False))  # one photo per camera (the truth's model)
    plan6, rec = plan_with_survey_points(site, plan0, 6)
    plan4, _ = plan_with_survey_points(site, plan0, 4)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    lines = [
        f"Sample site: 12 cameras, {len(plan0.placements)} placements, "
        f"{sum(len(p.adjoins) for p in plan0.placements)} adjoinments, {len(plan0.steps)} steps; "
        f"{len(seeds)} truth draws (seeds {seeds[0]}-{seeds[-1]}); photos rendered with the numpy renderer. "
        f"Survey tiles recommended: {', '.join(rec.ids)} (predicted world error "
        f"{' -> '.join(f'{v:.1f}' for v in rec.joint_dot_std_rms_mm)} mm at sigma 0.1 px).",
        "",
        "| plan | method | cameras ok | world RMS mm | predicted std mm | achieved / predicted: mean | min | max "
        "| within 25 % | centre RMS mm | centre z RMS | RMS px | solve s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    notes = []
    variants = {"open": ("open chain", plan0), "4": ("4 surveyed", plan4), "6": ("6 surveyed", plan6)}
    if "fixed" in args.plans.split(","):
        planf = plan_site(site, PlanOptions(all_extra_photos=True))
        variants["fixed"] = ("open chain, every camera fixed + every extra photo", planf)
        per_cam: dict = {}
        for c in planf.extra_photos:
            per_cam.setdefault(c.camera_name, []).append(c.name)
        notes.append(
            f"- every camera fixed: {len(planf.extra_photos)} possible extra photos (a complete grid in a further "
            f"step): {'; '.join(k + ': ' + str(len(v)) + ' (' + ', '.join(v) + ')' for k, v in sorted(per_cam.items()))}; "
            f"the other {len(plan0.cameras) - len(per_cam)} cameras 0; plan's predicted world error "
            f"{planf.stats.get('predicted_without_mm', float('nan')):.2f} -> "
            f"{planf.stats.get('predicted_with_mm', float('nan')):.2f} mm (main photos, sigma 0.1 px)"
        )
    if "loop" in args.plans.split(","):
        planl = plan_site(site, PlanOptions(all_extra_photos=True, close_loop=True))
        variants["loop"] = ("open chain, loop closed by a fixed camera + every extra photo", planl)
        notes.append(
            f"- loop closed: {planl.moves_total} moves / {len(planl.steps)} steps (against {plan0.moves_total} / "
            f"{len(plan0.steps)}), extra photos {', '.join(c.name for c in planl.extra_photos)}; plan's predicted "
            f"world error {planl.stats.get('predicted_without_mm', float('nan')):.2f} -> "
            f"{planl.stats.get('predicted_with_mm', float('nan')):.2f} mm (main photos, sigma 0.1 px)"
        )
    for label, plan in (variants[k] for k in args.plans.split(",")):
        skeleton = survey_skeleton(site, plan)
        survey0 = parse_survey(skeleton, check_files=False, require_photos=False)
        # an extra photo <camera>.sNN of a fixed camera is planned where its camera is
        planned = {
            c.name: site.camera(c.camera_id if c.fixed_pose and c.camera_id else c.name).to_camera()
            for c in survey0.photos
        }
        rows = []
        for s in seeds:
            r = run_seed(site, plan, skeleton, survey0, planned, s, ml=args.ml, methods=methods)
            rows.append(r)
            print(
                f"{label} seed {s}: "
                + "; ".join(
                    f"{m} {r[m]['world_rms_mm']:.1f} mm (pred {r[m]['world_std_mm']:.1f}, "
                    f"ratio {r[m]['world_ratio']:.2f}), "
                    f"z {r[m]['centre_z_rms']:.2f}" + (f", dcost {r[m]['dcost']:.1f}" if "dcost" in r[m] else "")
                    for m in r
                    if m != "render_s"
                )
                + f"; render {r['render_s']:.1f} s",
                flush=True,
            )
        for m in [m for m in rows[0] if m != "render_s"]:
            get = lambda k, m=m, rows=rows: np.array([r[m][k] for r in rows], float)
            ratio = get("world_ratio")
            lines.append(
                f"| {label} | {m} | {int(get('n_ok').sum())}/{len(plan.cameras) * len(rows)} "
                f"| {np.sqrt(np.mean(get('world_rms_mm') ** 2)):.2f} "
                f"| {np.sqrt(np.mean(get('world_std_mm') ** 2)):.2f} | {np.mean(ratio):.2f} | {ratio.min():.2f} "
                f"| {ratio.max():.2f} | {np.mean(np.abs(ratio - 1) <= 0.25) * 100:.0f} % "
                f"| {np.sqrt(np.mean(get('centre_rms_mm') ** 2)):.1f} | {np.sqrt(np.mean(get('centre_z_rms') ** 2)):.2f} "
                f"| {np.mean(get('rms_px')):.3f} | {np.median(get('time_s')):.2f} |"
            )
        rms = {m: np.sqrt(np.mean([r[m]["world_rms_mm"] ** 2 for r in rows])) for m in rows[0] if m != "render_s"}
        for m in [m for m in rms if m not in ("joint", "tsai") or ("joint" not in rms and m != "tsai")]:
            q = np.array([r[m]["world_rms_mm"] / r["tsai"]["world_rms_mm"] for r in rows])
            notes.append(
                f"- {label}: {m} / per-camera Tsai world error {rms[m] / rms['tsai']:.2f} (per draw median "
                f"{np.median(q):.2f}, range {q.min():.2f}-{q.max():.2f})"
            )
        if "joint" not in rms:
            continue
        jt = np.array([r["joint"]["world_rms_mm"] / r["tsai"]["world_rms_mm"] for r in rows])
        notes.append(
            f"- {label}: joint / per-camera Tsai world error {rms['joint'] / rms['tsai']:.2f} (RMS over the "
            f"draws; per draw median {np.median(jt):.2f}, range {jt.min():.2f}-{jt.max():.2f}); pooled "
            "achieved / predicted "
            + ", ".join(
                f"{m} {rms[m] / np.sqrt(np.mean([r[m]['world_std_mm'] ** 2 for r in rows])):.2f}"
                for m in rms
                if m != "tsai" and not m.startswith("ML")
            )
        )
    load = os.getloadavg()[0]
    lines += [""] + notes + [f"- run time {time.perf_counter() - t_all:.0f} s, load (1 min) at the end {load:.1f}"]
    text = "\n".join(lines)
    print(text)
    if args.md:
        pathlib.Path(args.md).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
