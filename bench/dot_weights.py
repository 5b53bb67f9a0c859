"""Benchmark: doubtful dots weighed by their own std (the grid finder's ``sigma_px``) vs every dot alike.

Run: ``.venv/bin/python bench/dot_weights.py [--seeds N] [--first-seed S] [--md FILE]``

For each seed, the small photo survey of ``core.sim.demo.write_photo_survey`` (the sample site's
first cameras planned, the truth drawn as the demo draws it, one photo per camera rendered by the
numpy renderer) is written, then in ONE photo a few dots are partly hidden
(``core.sim.synthetic.occlusion.cover_part_of_dot``: a band of 15-25 % of the dot painted at the
board's level, as a foot, a cable or a torn corner would; the finder passes such a dot on flagged
doubtful with its own residual as ``sigma_px``). The survey is solved from the images by
``calibrate_survey`` four times in the same run on the same photos:

- ``alike`` (``PipelineOptions(dot_weights=False)``, ``NetworkOptions(readmit_dots=False)``: main
  before this change): every dot of a photo at the photo's noise, an excluded dot excluded for good;
- ``alike+readmit``: the same, with the dots excluded as off taken back when the solution without
  them predicts them within the outlier threshold (``NetworkOptions.readmit_dots``);
- ``weighted``: each dot by its own std (Tsai, the joint solve, the outlier test, the sigma
  estimate), no re-admission;
- ``weighted+readmit``: both (the default).

(The joint solve's options are set through ``core.calib.joint.NetworkOptions``, replaced for the
run by one with ``readmit_dots`` fixed: the pipeline has no switch for it.)

Figures per seed and method: the world error of the damaged photo (the TRUE dots projected through
the TRUE camera, back-projected through the estimated one, RMS over its dots, mm) and of all photos,
its camera-centre error (mm), the network sigma (px), how many of its dots were excluded as off, and
the verdict's flags on that photo (``core.report.verdict``).
"""

from __future__ import annotations

import argparse
import functools
import os
import resource
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from own_tree import bind_own_tree  # noqa: E402

bind_own_tree()

import numpy as np  # noqa: E402

import domino_grid.core.calib.joint as joint_mod  # noqa: E402
from domino_grid.core.calib.network_solver import NetworkOptions  # noqa: E402
from domino_grid.core.io.survey import load_survey  # noqa: E402
from domino_grid.core.pipeline import PipelineOptions, calibrate_survey  # noqa: E402
from domino_grid.core.report.verdict import verdict_for_run  # noqa: E402
from domino_grid.core.sim.demo import partly_hide_photo_dots, write_photo_survey  # noqa: E402
from domino_grid.core.sim.scoring import world_errors_mm  # noqa: E402

#: The methods compared, (pipeline options, NetworkOptions.readmit_dots): "alike" is main before the change.
METHODS = {
    "alike": (PipelineOptions(dot_weights=False), False),
    "alike+readmit": (PipelineOptions(dot_weights=False), True),
    "weighted": (PipelineOptions(), False),
    "weighted+readmit": (PipelineOptions(), True),
}


def calibrate_by(survey, method: str):
    """``calibrate_survey`` by one of :data:`METHODS`: (the run, its CPU s)."""
    opts, readmit = METHODS[method]
    joint_mod.NetworkOptions = functools.partial(NetworkOptions, readmit_dots=readmit)  # type: ignore[misc]
    t0 = resource.getrusage(resource.RUSAGE_SELF).ru_utime
    try:
        run_ = calibrate_survey(survey, opts)
    finally:
        joint_mod.NetworkOptions = NetworkOptions  # type: ignore[misc]
    return run_, resource.getrusage(resource.RUSAGE_SELF).ru_utime - t0


def damage(made: dict, photo: str, n_dots: int, seed: int) -> list[int]:
    """Partly hide ``n_dots`` dots of ``photo`` (its file rewritten); returns their indices (grid order)."""
    return partly_hide_photo_dots(made, photo, n_dots, np.random.default_rng([seed, 7]))


def score(run_, truth, photo: str) -> dict:
    out = {}
    errs = []
    for o in run_.photos:
        if o.status != "ok":
            continue
        e = world_errors_mm(o.camera, truth.cameras[o.name], truth.dots_world_m[o.name])
        errs.append(e)
        if o.name == photo:
            out["world_mm"] = float(np.sqrt(np.mean(e**2)))
            out["centre_mm"] = float(np.linalg.norm(o.camera.position_m - truth.cameras[photo].position_m) * 1000)
    out["world_all_mm"] = float(np.sqrt(np.mean(np.concatenate(errs) ** 2))) if errs else float("nan")
    net = run_.network
    out["sigma_px"] = float(net.sigma_px) if net is not None else float("nan")
    out["excluded"] = sum(1 for f in (net.faults if net else ()) if f.kind == "dot" and f.photo == photo)
    v = verdict_for_run(run_)
    cam = next((c for c in v.cameras if c.name == photo), None)
    out["light"] = cam.light if cam is not None else "?"
    out["flags"] = [f.what for f in cam.flags] if cam is not None else []
    out["verdict"] = v.word
    return out


def _fmt(v, f="{:.2f}") -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f.format(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--cameras", type=int, default=4)
    ap.add_argument("--dots", type=int, default=3, help="dots partly hidden in the damaged photo")
    ap.add_argument("--md", help="write the table to this Markdown file")
    a = ap.parse_args()
    lines = [
        "| seed | photo | doubtful | method | photo | world err, photo mm | world err, all mm | sigma px | "
        "dots excluded | light | flags | cpu s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    agg: dict[str, dict[str, list]] = {m: {} for m in METHODS}
    for seed in range(a.first_seed, a.first_seed + a.seeds):
        with tempfile.TemporaryDirectory() as tmp:
            made = write_photo_survey(tmp, a.cameras, seed=seed)
            survey = load_survey(made["survey"])
            photo = survey.photos[seed % len(survey.photos)].name
            damage(made, photo, a.dots, seed)
            for label in METHODS:
                run_, cpu = calibrate_by(survey, label)
                s = score(run_, made["truth"], photo)
                o = next(o for o in run_.photos if o.name == photo)
                nd = int(o.detection.doubtful.sum()) if o.detection is not None and o.detection.found else None
                g = agg[label]
                for k, v in (
                    ("ok", o.status == "ok"),
                    ("world", s.get("world_mm")),
                    ("all", s["world_all_mm"]),
                    ("excluded", s["excluded"]),
                    ("green", s["light"] == "green"),
                ):
                    g.setdefault(k, []).append(v)
                lines.append(
                    f"| {seed} | {photo} | {_fmt(nd, '{}')} | {label} | {o.status} | {_fmt(s.get('world_mm'))} | "
                    f"{_fmt(s['world_all_mm'])} | {_fmt(s['sigma_px'], '{:.3f}')} | {s['excluded']} | {s['light']} | "
                    f"{'; '.join(s['flags'])[:90]} | {cpu:.1f} |"
                )
                print(lines[-1], flush=True)
    lines += [
        "",
        "| method | damaged photo calibrated | its world err mm (mean, where both) | all cameras world err mm "
        "(mean) | dots excluded (total) | damaged photo green |",
        "|---|---|---|---|---|---|",
    ]
    both = [i for i in range(a.seeds) if all(g["ok"][i] for g in agg.values())]
    for label, g in agg.items():
        lines.append(
            f"| {label} | {sum(g['ok'])}/{a.seeds} | {_fmt(float(np.mean([g['world'][i] for i in both])) if both else None)} | "
            f"{_fmt(float(np.mean(g['all'])))} | {sum(g['excluded'])} | {sum(g['green'])}/{a.seeds} |"
        )
    print("\n".join(lines[-6:]))
    if a.md:
        with open(a.md, "w") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
