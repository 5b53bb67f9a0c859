"""`predict SURVEY.json --out DIR`: predicted calibration accuracy from the plan alone (no photos).

Writes ``DIR/prediction.json`` (per camera: single-view and network centre std, floor error std;
per placement: std) and ``DIR/predicted_error_map.png``. Exit 0, or 2 for bad input.
"""

from __future__ import annotations

import argparse

import cv2

from ..core.io.survey import atomic_write_bytes, load_survey, write_json
from ..core.plan.prediction import DEFAULT_SIGMA_PX, error_map_image, predict_survey
from ._common import output_dir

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


def run(args: argparse.Namespace) -> int:
    out = output_dir(args.out)
    if not args.sigma_px > 0:
        from ..core.errors import InputError

        raise InputError(f"--sigma-px must be positive, got {args.sigma_px}")
    survey = load_survey(args.survey, check_files=False, require_photos=False)
    pred = predict_survey(survey, args.sigma_px)
    write_json(out / "prediction.json", pred.to_dict())
    ok, buf = cv2.imencode(".png", error_map_image(pred))
    atomic_write_bytes(out / "predicted_error_map.png", buf.tobytes())
    worst = max(
        pred.cameras,
        key=lambda c: float(
            (c.network_centre_std_m if c.network_centre_std_m is not None else c.centre_std_m) @ [1, 1, 1]
        ),
    )
    for c in pred.cameras:
        std = c.network_centre_std_m if c.network_centre_std_m is not None else c.centre_std_m
        print(f"{c.name}: centre +/- {1000 * max(std):.1f} mm ({c.n_dots} dots)")
    world = (
        f"; world error {pred.world_std_rms_mm:.1f} mm RMS over the grids' dots (joint network)"
        if pred.world_std_rms_mm is not None
        else ""
    )
    print(
        f"{args.survey}: predicted for {len(pred.cameras)} cameras at sigma {args.sigma_px} px{world}; "
        f"least accurate {worst.name} -> {out / 'prediction.json'}"
    )
    return 0
