"""`predict SURVEY.json --out DIR`: predicted calibration accuracy from the plan alone (no photos).

Writes ``DIR/prediction.json`` (per camera: single-view and network centre std, floor error std;
per placement: std) and ``DIR/predicted_error_map.png``. Exit 0, or 2 for bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..core.io.outputs import MANIFEST, RunOutputs, check_no_overlap, check_output_dir, command_line
from ._common import sigma_flag, stdout

#: core.plan.prediction.DEFAULT_SIGMA_PX (here so the parser needs no numpy import; a test checks it).
DEFAULT_SIGMA_PX = 0.1

NAME = "predict"
HELP = "predicted calibration uncertainty of a planned survey (no photos needed)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("survey", metavar="SURVEY.json", help="survey (e.g. the plan's survey.json)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument(
        "--sigma-px",
        type=float,
        default=DEFAULT_SIGMA_PX,
        help=f"assumed dot localisation std per axis, px (default {DEFAULT_SIGMA_PX})",
    )


#: What `predict` writes at the top of its output folder.
PREDICT_SET = ("prediction.json", "predicted_error_map.png")


def run(args: argparse.Namespace) -> int:
    sigma_flag(args.sigma_px)
    out = check_output_dir(args.out)

    from ..core.io.images import write_png
    from ..core.io.survey import load_survey, write_json
    from ..core.plan.prediction import error_map_image, predict_survey

    survey = load_survey(args.survey, check_files=False, require_photos=False)
    inputs = [("survey", args.survey)]
    check_no_overlap(inputs, [(n, str(out / n), False) for n in (*PREDICT_SET, MANIFEST)])
    pred = predict_survey(survey, args.sigma_px)
    with RunOutputs(out, kind=NAME, command=command_line(), known=PREDICT_SET, inputs=inputs) as ro:
        write_json(ro.staging / "prediction.json", pred.to_dict())
        write_png(ro.staging / "predicted_error_map.png", error_map_image(pred))
        ro.commit()
    worst = max(
        pred.photos,
        key=lambda c: float(
            (c.network_centre_std_m if c.network_centre_std_m is not None else c.centre_std_m) @ [1, 1, 1]
        ),
    )
    for c in pred.photos:
        std = c.network_centre_std_m if c.network_centre_std_m is not None else c.centre_std_m
        stdout(f"{c.name}: centre +/- {1000 * max(std):.1f} mm ({c.n_dots} dots)")
    world = (
        f"; world error {pred.joint_dot_std_rms_mm:.1f} mm RMS over the grids' dots (joint network)"
        if pred.joint_dot_std_rms_mm is not None
        else ""
    )
    stdout(
        f"{args.survey}: predicted for {len(pred.photos)} cameras at sigma {args.sigma_px} px{world}; "
        f"least accurate {worst.name} -> {Path(args.out) / 'prediction.json'}"
    )
    return 0
