"""Benchmark: leapfrog plans against cameras that are not aimed exactly as planned.

Run: ``.venv/bin/python bench/aim_tolerance.py [--tolerances 0 1] [--errors 0.3 1 2] [--trials 3] [--md FILE]``

The sample site (12 cameras) is planned with each ``PlanOptions.aim_tolerance_deg`` (``plan
--aim-tolerance-deg``; 0 is the default: cameras aimed to the plan by their live view). Each plan is
then met by cameras mounted off their planned aim, side by side in one run:

- **rules**: every camera turned by exactly E degrees about a random axis (and rolled by N(0, E)),
  the plan re-validated (``validate_plan``: every grid dot fully in view with the 8 px margin, no
  stray dot of the step in view); cameras whose grid breaks a rule, summed over the trials;
- **finder**: a truth drawn as the demo draws it (``survey_truth``: tiles off by the survey's
  adjoinment sigmas, cameras off by 2 cm and N(0, E) degrees per axis; a fixed camera's photos
  share its mounting), every planned photo (extra photos included)
  rendered with the numpy renderer, the grid finder run for the planned rows x cols; photos whose
  grid is found (every dot within 2 px of its true image, or within 3 of its stated sigma_px: a dot
  the finder flags doubtful and states a large sigma_px for), refused, or wrong.

Also the plan's tile moves, steps, predicted world error (mm, 0.1 px) and planning CPU time.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation

if __package__ in (None, ""):
    from own_tree import bind_own_tree

    bind_own_tree()

from domino_grid.core.detect.grid_finder import find_grid  # noqa: E402
from domino_grid.core.io.plan import survey_skeleton  # noqa: E402
from domino_grid.core.io.survey import parse_survey  # noqa: E402
from domino_grid.core.plan.leapfrog import PlanOptions, plan_site, validate_plan  # noqa: E402
from domino_grid.core.sim.sample_site import sample_site  # noqa: E402
from domino_grid.core.sim.synthetic.survey_truth import render_step_photo, survey_truth  # noqa: E402


def turned_site(site, rng, error_deg: float):
    """Every camera turned by exactly ``error_deg`` about a random axis through its centre, rolled by N(0, error_deg)."""
    cams = []
    for c in site.cameras:
        p, d = np.asarray(c.position_m, float), np.asarray(c.look_at_m, float) - np.asarray(c.position_m, float)
        axis = rng.normal(size=3)
        axis -= axis.dot(d) / d.dot(d) * d
        d2 = Rotation.from_rotvec(axis / np.linalg.norm(axis) * math.radians(error_deg)).apply(d)
        cams.append(dataclasses.replace(c, look_at_m=tuple(p + d2), roll_deg=c.roll_deg + rng.normal(0.0, error_deg)))
    return dataclasses.replace(site, cameras=tuple(cams))


def rule_breaks(site, plan, error_deg: float, trials: int, seed: int) -> int:
    rng = np.random.default_rng(seed)
    n = 0
    for _ in range(trials):
        problems = validate_plan(turned_site(site, rng, error_deg), plan)
        n += sum(any(p.startswith(c.name + ":") for p in problems) for c in site.cameras)
    return n


def aimed_photos(site, plan, error_deg: float, trials: int, seed: int):
    """Every planned photo of ``plan`` met by a truth drawn as the demo draws it (module docstring),
    ``trials`` times: yields (the survey's photo entry, the rendered image, the dots' true images px)."""
    survey0 = parse_survey(survey_skeleton(site, plan), check_files=False, require_photos=False)
    planned = {c.name: site.camera(c.physical_camera_id).to_camera() for c in survey0.photos}
    for t in range(trials):
        truth = survey_truth(
            survey0, planned, np.random.default_rng([seed, t]), position_sigma_m=0.02, aim_sigma_deg=error_deg
        )
        by_id = {p.id: p for p in truth.placements}
        for ph in survey0.photos:
            on_floor = [by_id[i] for i in plan.steps[ph.step].placements]
            img = render_step_photo(
                truth.cameras[ph.name],
                on_floor,
                site.target,
                rng=np.random.default_rng([seed, t, ph.step]),
                supersample=2,
            )
            yield ph, img, truth.cameras[ph.name].project(truth.dots_world_m[ph.name])


def finder_outcomes(site, plan, error_deg: float, trials: int, seed: int) -> tuple[int, int, int]:
    found = refused = wrong = 0
    for ph, img, uv in aimed_photos(site, plan, error_deg, trials, seed):
        g = find_grid(img, ph.grid.rows, ph.grid.cols)
        if not g.found:
            refused += 1
            continue
        off = np.min(np.linalg.norm(g.points_px[:, None] - uv[None], axis=2), axis=1)
        ok = bool(np.all(off < np.maximum(2.0, 3.0 * g.sigma_px)))  # a doubtful dot carries its own sigma
        found, wrong = (found + 1, wrong) if ok else (found, wrong + 1)
    return found, refused, wrong


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tolerances", type=float, nargs="+", default=[0.0, 1.0])
    ap.add_argument("--errors", type=float, nargs="+", default=[0.3, 1.0, 2.0])
    ap.add_argument("--trials", type=int, default=3)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--md", default=None, help="also write the table as Markdown to this file")
    args = ap.parse_args(argv)
    site = sample_site()
    head = "| plan tolerance | moves | steps | predicted mm | plan CPU s |"
    head += "".join(f" rules broken at {e:g} deg | finder found / refused / wrong at {e:g} deg |" for e in args.errors)
    lines = [head, "|" + "---|" * (5 + 2 * len(args.errors))]
    for tol in args.tolerances:
        t0 = time.process_time()
        plan = plan_site(site, PlanOptions(aim_tolerance_deg=tol))
        cpu = time.process_time() - t0
        n_photos = len(plan.cameras) + len(plan.extra_photos)
        row = f"| {tol:g} deg | {plan.moves_total} | {len(plan.steps)} | {plan.joint_dot_std_rms_mm:.1f} | {cpu:.1f} |"
        for e in args.errors:
            br = rule_breaks(site, plan, e, args.trials, args.seed)
            f, r, w = finder_outcomes(site, plan, e, args.trials, args.seed)
            row += f" {br} of {len(site.cameras) * args.trials} | {f} / {r} / {w} of {n_photos * args.trials} |"
        lines.append(row)
        print(row, flush=True)
    text = "\n".join(lines)
    print("\n" + text)
    if args.md:
        with open(args.md, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
