"""The 12-camera rendered demo's photos solved with each dot at its own std and with every dot alike.

Run: ``.venv/bin/python bench/dot_weights_demo.py DEMO_DIR`` where DEMO_DIR is a folder ``demo --out``
wrote (``survey.json``, ``photos/``, ``truth.json``; read only). Prints, side by side from one run,
per method (those of bench/dot_weights.py) the verdict word and its amber / red cameras, the network sigma, the world error against
the truth (each camera's grid dots projected through the TRUE camera and back-projected through the
estimated one, RMS over all cameras, mm), and per camera with doubtful dots: how many, their
``sigma_px``, how many were excluded, its light and flags.
"""

from __future__ import annotations

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from own_tree import bind_own_tree  # noqa: E402

bind_own_tree()

import numpy as np  # noqa: E402
from dot_weights import METHODS, calibrate_by  # noqa: E402

from domino_grid.core.geometry.camera_model import TsaiCamera  # noqa: E402
from domino_grid.core.io.survey import load_survey  # noqa: E402
from domino_grid.core.report.verdict import verdict_for_run  # noqa: E402
from domino_grid.core.sim.scoring import world_errors_mm  # noqa: E402


def main() -> None:
    folder = sys.argv[1]
    survey = load_survey(os.path.join(folder, "survey.json"))
    with open(os.path.join(folder, "truth.json")) as f:
        truth = {n: TsaiCamera.from_dict(d) for n, d in json.load(f)["cameras"].items()}
    for label in METHODS:  # bench/dot_weights.py's
        run_, cpu = calibrate_by(survey, label)
        v = verdict_for_run(run_)
        errs, per = [], {}
        for o in run_.photos:
            if o.status != "ok" or o.survey_photo.grid is None:
                continue
            e = world_errors_mm(o.camera, truth[o.name], o.survey_photo.grid.points_world_m())
            errs.append(e)
            per[o.name] = float(np.sqrt(np.mean(e**2)))
        world = float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))
        net = run_.network
        lights = {c.name: c.light for c in v.cameras if c.light != "green"}
        print(
            f"{label}: verdict {v.word}, non-green {lights}, sigma {net.sigma_px if net else float('nan'):.4f} px, "
            f"world error RMS {world:.2f} mm, floor std RMS {run_.result['summary'].get('world_std_rms_mm')}, "
            f"cpu {cpu:.1f} s"
        )
        for o in run_.photos:
            det = o.detection
            if det is None or not det.found or not det.doubtful.any():
                continue
            ex = [f for f in (net.faults if net else ()) if f.kind == "dot" and f.photo == o.name]
            cam = next(c for c in v.cameras if c.name == o.name)
            print(
                f"  {o.name}: {int(det.doubtful.sum())} doubtful (sigma_px {np.round(det.sigma_px[det.doubtful], 2)}, "
                f"noise {det.diagnostics.noise_px:.3f}), {len(ex)} dots excluded, world error {per.get(o.name, float('nan')):.2f} mm, "
                f"rms {o.rms_px:.3f} px (weighted {o.rms_weighted_px}), light {cam.light}: {[f.what for f in cam.flags]}"
            )


if __name__ == "__main__":
    main()
