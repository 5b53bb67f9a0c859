"""`find-grid`: find an R x C dot grid in each photo and print or write its grid JSON.

    domino find-grid IMAGE... --rows R --cols C [--polarity light|dark|auto] [--json OUT]
                     [--tile-length-m M --tile-width-m M --dot-size-m M --dot-shape square|round]
                     [--max-missing N]

Output (docs/file_format.md, ``domino-grid/1``): one object per image, or a list of them when several
images are given, on stdout unless ``--json OUT`` (written atomically: a temporary file in the
same folder, then ``os.replace``; never onto one of the images). Exit codes: 0 every grid found, 1
some grid not found (its ``reason`` says why) or the JSON could not be written, 2 bad usage or an
unreadable image (one line naming the file; every image's header is checked before any search).

A found grid's JSON also gives each dot's estimated localisation std (``sigma_px``) and the dots
that sit off their neighbours beyond the photo's own noise (``doubtful``, [r, c] each): they are
passed on, not refused (docs/file_format.md). ``--max-missing N`` (default 0: today's output, every
found grid has rows*cols numeric points) also accepts a grid lacking up to N dots (cut by the photo's
border or hidden): its ``points_px`` then has null at those dots and ``missing`` lists them ([r, c]).
"""

from __future__ import annotations

import argparse
import json
import os

from ..core.errors import DominoError, InputError
from ._common import number_flag, stdout

#: core.detect.grid_finder's POLARITIES and METHODS (kept here so that the parser, and a refused
#: flag, need no numpy / OpenCV import; tests/core/test_cli_find_grid.py checks they agree).
POLARITIES = ("light", "dark", "auto")
METHODS = ("production", "paper")
#: core.target.DOT_SHAPES (checked by the same test).
DOT_SHAPES = ("square", "round")
#: core.detect.detection.GridFinderOptions.max_missing's limit (the same test checks it).
MAX_MISSING_LIMIT = 4
#: The paper's domino tile (core.target.DominoTarget's defaults).
TILE_LENGTH_M, TILE_WIDTH_M, DOT_SIZE_M = 1.020, 0.764, 0.216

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
    parser.add_argument(
        "--tile-length-m",
        type=float,
        default=TILE_LENGTH_M,
        metavar="M",
        help=f"tile length, metres (default {TILE_LENGTH_M}; the survey's target when calibrating)",
    )
    parser.add_argument(
        "--tile-width-m",
        type=float,
        default=TILE_WIDTH_M,
        metavar="M",
        help=f"tile width, metres (default {TILE_WIDTH_M})",
    )
    parser.add_argument(
        "--dot-size-m",
        type=float,
        default=DOT_SIZE_M,
        metavar="M",
        help=f"side of a square dot or diameter of a round one, metres (default {DOT_SIZE_M})",
    )
    parser.add_argument(
        "--dot-shape",
        choices=DOT_SHAPES,
        default="square",
        help="'square' dots (default: the domino tile's) or 'round' ones (printed targets)",
    )
    parser.add_argument(
        "--max-missing",
        type=int,
        default=0,
        metavar="N",
        help=f"accept a grid lacking up to N dots, 0 to {MAX_MISSING_LIMIT} (cut by the border or hidden): "
        "null in points_px there and their [r, c] in 'missing' (default 0: such a photo is not found)",
    )
    parser.add_argument(
        "--method",
        choices=METHODS,
        default="production",
        help="'production' (default) or 'paper' (Olsen & Hoover 2001, the reference)",
    )


def run(args: argparse.Namespace) -> int:
    from ..core.io.limits import MAX_GRID_SIDE
    from ..core.io.outputs import check_export_file, check_no_overlap, write_error

    if args.rows < 2 or args.cols < 2:
        raise InputError(f"--rows and --cols must be >= 2, got {args.rows} x {args.cols}")
    if max(args.rows, args.cols) > MAX_GRID_SIDE:
        raise InputError(f"--rows and --cols must be at most {MAX_GRID_SIDE}, got {args.rows} x {args.cols}")
    if not (0 <= args.max_missing <= MAX_MISSING_LIMIT):
        raise InputError(f"--max-missing must be 0 to {MAX_MISSING_LIMIT}, got {args.max_missing}")
    if args.max_missing and args.method == "paper":
        raise InputError("--max-missing needs the production method (the paper's finds whole grids only)")
    if args.method == "paper" and (args.rows < 3 or args.cols < 3):
        raise InputError("the paper's method needs at least 3 rows and 3 columns (Olsen & Hoover 2001, Sec. 4.2)")
    for flag, v in (
        ("--tile-length-m", args.tile_length_m),
        ("--tile-width-m", args.tile_width_m),
        ("--dot-size-m", args.dot_size_m),
    ):
        number_flag(v, flag, positive=True, maximum=100.0, example="1.02")
    from ..core.detect.grid_finder import GridFinderOptions, find_grid, with_missing_hint
    from ..core.io.images import image_header, load_image
    from ..core.io.survey import atomic_write_text
    from ..core.target import DominoTarget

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
    if args.json_out:
        folder = os.path.dirname(os.path.abspath(args.json_out))
        if len(folder) < 4000 and not os.path.isdir(folder):
            raise InputError(
                f"the output folder {folder} does not exist; create it or choose another --json path",
                path=args.json_out,
            )
        out = check_export_file(args.json_out, flag="--json")
        check_no_overlap([("image", p) for p in args.images], [("--json", str(out), False)])
    # fail fast on a missing, special, huge or unknown file before spending time on the others
    for path in args.images:
        image_header(path)
    options = GridFinderOptions(polarity=args.polarity, method=args.method, target=target, max_missing=args.max_missing)
    results = []
    for path in args.images:
        image = load_image(path)
        try:
            detection = with_missing_hint(
                image, find_grid(image, args.rows, args.cols, options=options), options, "--max-missing {n}"
            )
            results.append(detection.to_dict(image=path))
        except DominoError as exc:
            results.append(_not_found(path, args, str(exc)))
        except Exception as exc:  # noqa: BLE001 - one image never loses the others
            results.append(_not_found(path, args, f"the grid finder failed ({type(exc).__name__}: {exc})"))
    payload = results[0] if len(results) == 1 else results
    text = json.dumps(payload, indent=1) + "\n"
    if args.json_out:
        try:
            atomic_write_text(args.json_out, text)
        except OSError as exc:
            raise write_error(exc, args.json_out) from None
    else:
        stdout(text.rstrip("\n"))
    return 0 if all(r["found"] for r in results) else 1


def _not_found(path: str, args: argparse.Namespace, reason: str) -> dict:
    return {
        "format": "domino-grid/1",
        "image": path,
        "rows": args.rows,
        "cols": args.cols,
        "found": False,
        "points_px": [],
        "time_s": 0.0,
        "reason": reason,
    }
