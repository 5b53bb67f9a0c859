"""`find-grid`: find an R x C dot grid in each photo and print or write its grid JSON.

    domino find-grid IMAGE... --rows R --cols C [--polarity light|dark|auto] [--json OUT]
                     [--tile-length-m M --tile-width-m M --dot-size-m M --dot-shape square|round]

Output (CONTRACT.md, ``domino-grid/1``): one object per image, or a list of them when several
images are given, on stdout unless ``--json OUT`` (written atomically: a temporary file in the
same folder, then ``os.replace``). Exit codes: 0 every grid found, 1 some grid not found
(its ``reason`` says why), 2 bad usage or an unreadable image (one line naming the file).

A found grid's JSON also gives each dot's estimated localisation std (``sigma_px``) and the dots
that sit off their neighbours beyond the photo's own noise (``doubtful``, [r, c] each): they are
passed on, not refused (docs/file_format.md).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from ..core.detect.grid_finder import METHODS, POLARITIES, GridFinderOptions, find_grid, load_image
from ..core.errors import InputError
from ..core.io.survey import atomic_write_text
from ..core.target import DOT_SHAPES, DominoTarget

NAME = "find-grid"
HELP = "find an R x C dot grid in each photo; print or write its grid JSON (domino-grid/1)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("images", nargs="+", metavar="IMAGE", help="photo(s): PNG, JPEG, TIFF (8 or 16 bit)")
    parser.add_argument("--rows", type=int, required=True, help="dots along the grid's rows direction (>= 2)")
    parser.add_argument("--cols", type=int, required=True, help="dots along the grid's columns direction (>= 2)")
    parser.add_argument(
        "--polarity",
        choices=POLARITIES,
        default="auto",
        help="light dots on dark boards, dark dots on light boards, or try both (default)",
    )
    parser.add_argument(
        "--json", dest="json_out", metavar="OUT", help="write the JSON to OUT (atomically) instead of stdout"
    )
    d = DominoTarget()
    parser.add_argument(
        "--tile-length-m",
        type=float,
        default=d.tile_length_m,
        metavar="M",
        help=f"tile length, metres (default {d.tile_length_m}; the survey's target when calibrating)",
    )
    parser.add_argument(
        "--tile-width-m",
        type=float,
        default=d.tile_width_m,
        metavar="M",
        help=f"tile width, metres (default {d.tile_width_m})",
    )
    parser.add_argument(
        "--dot-size-m",
        type=float,
        default=d.dot_size_m,
        metavar="M",
        help=f"side of a square dot or diameter of a round one, metres (default {d.dot_size_m})",
    )
    parser.add_argument(
        "--dot-shape",
        choices=DOT_SHAPES,
        default=d.dot_shape,
        help="'square' dots (default: the domino tile's) or 'round' ones (printed targets)",
    )
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="production",
        help="'production' (default) or 'paper' (Olsen & Hoover 2001, the reference)",
    )


def _write_atomic(path: str, text: str) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError(
            f"the output folder {folder} does not exist; create it or choose another --json path", path=path
        )
    atomic_write_text(path, text)


def run(args: argparse.Namespace) -> int:
    if args.rows < 2 or args.cols < 2:
        raise InputError(f"--rows and --cols must be >= 2, got {args.rows} x {args.cols}")
    if args.method == "paper" and (args.rows < 3 or args.cols < 3):
        raise InputError("the paper's method needs at least 3 rows and 3 columns (Olsen & Hoover 2001, Sec. 4.2)")
    # fail fast on a missing file before spending time on the others
    for path in args.images:
        if not os.path.isfile(path):
            raise InputError(
                "image file not found; check the path" if not os.path.isdir(path) else "is a folder, not an image file",
                path=path,
            )
    for flag, v in (
        ("--tile-length-m", args.tile_length_m),
        ("--tile-width-m", args.tile_width_m),
        ("--dot-size-m", args.dot_size_m),
    ):
        if not v > 0:
            raise InputError(f"must be a positive length in metres, got {v}", field=flag)
    target = DominoTarget(
        tile_length_m=args.tile_length_m,
        tile_width_m=args.tile_width_m,
        dot_size_m=args.dot_size_m,
        dot_shape=args.dot_shape,
    )
    if target.dot_size_m >= min(target.pitch_length_m, target.pitch_width_m):
        raise InputError(
            f"a {target.dot_size_m} m dot is not smaller than the dot pitch "
            f"({min(target.pitch_length_m, target.pitch_width_m):.3f} m, half a tile): check the units",
            field="--dot-size-m",
        )
    options = GridFinderOptions(polarity=args.polarity, method=args.method, target=target)
    results = []
    for path in args.images:
        image = load_image(path)
        detection = find_grid(image, args.rows, args.cols, options=options)
        results.append(detection.to_dict(image=path))
    payload = results[0] if len(results) == 1 else results
    text = json.dumps(payload, indent=1) + "\n"
    if args.json_out:
        _write_atomic(args.json_out, text)
    else:
        sys.stdout.write(text)
        sys.stdout.flush()
    return 0 if all(r["found"] for r in results) else 1
