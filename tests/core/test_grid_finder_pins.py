"""Pinned answers of the production grid finder: a speed-up must not change what it finds.

tests/data/finder_pins.json holds, for a few real photos (tests/data/real_photos) and seeded
synthetic photos of both renderers (core.sim.synthetic), what ``find_grid`` answered when the
pins were written: found or refused (and the first words of the reason), the ordered dot centres
and the doubtful flags. The finder's speed-ups are meant to leave these answers unchanged (to
~1e-4 px: the benchmark's photos are diffed the same way); accuracy itself is tested against the
truth elsewhere (test_grid_finder.py, test_raster_photos.py, test_real_photos.py). A deliberate
change of the finder's answers rewrites the pins:

    .venv/bin/python tests/core/test_grid_finder_pins.py --write
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np
import pytest

from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid, load_image
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS, RASTER_CONDITIONS, grid_photo, raster_photo
from domino_grid.core.target import DominoTarget

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(os.path.dirname(HERE), "data")
PINS = os.path.join(DATA, "finder_pins.json")
#: the printed sheet of the real photos (as in test_real_photos.py)
SHEET = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")
#: centres must agree with the pins to this, px (JPEG decoding and float order aside, a
#: speed-up that changes nothing answers within ~1e-5 px)
CENTRE_TOL_PX = 1e-3
#: the second renderer's photos themselves differ with numpy's version (float rounding: under
#: Blender 4.2's numpy 1.26 the pixels of raster_clean_5x6 differ from numpy 2.5's, and the
#: centres by up to 0.012 px); under another numpy than the pins' the raster cases are held to
#: this instead (below the 0.03 px the finder must reach on that renderer)
RASTER_OTHER_NUMPY_TOL_PX = 0.03
#: the key of the pins file naming the library versions the pins were written with
WRITTEN_WITH = "_written_with"

#: (name, source, condition, rows, cols, seed); source "real" takes a photo path under
#: tests/data/real_photos and no seed
CASES = [
    ("real_sony_frame01", "real", "sony_dsc_hx5v_square/frame01.jpg", 4, 3, None),
    ("real_sony_frame07", "real", "sony_dsc_hx5v_square/frame07.jpg", 4, 3, None),
    ("real_sony_frame12", "real", "sony_dsc_hx5v_square/frame12.jpg", 4, 3, None),
    ("real_bumblebee_left02", "real", "bumblebee2_square_stereo/left02.jpg", 4, 3, None),
    ("real_bumblebee_right05", "real", "bumblebee2_square_stereo/right05.jpg", 4, 3, None),
    ("clean_5x7", "grid", "clean", 5, 7, 10_003),
    ("clutter10_4x6", "grid", "clutter10", 4, 6, 10_011),
    ("noise_6x4", "grid", "noise", 6, 4, 10_007),
    ("round_dots_3x5", "grid", "round_dots", 3, 5, 10_002),
    ("extra_tiles_4x5", "grid", "extra_tiles", 4, 5, 10_004),
    ("raster_clean_5x6", "raster", "clean", 5, 6, 20_001),
    ("raster_tiles_4x4", "raster", "tiles", 4, 4, 20_005),
    ("raster_camera_6x5", "raster", "camera", 6, 5, 20_002),
]


def _photo(source: str, condition: str, rows: int, cols: int, seed):
    """(image, options) of a case: the options a survey's target would give."""
    if source == "real":
        return load_image(os.path.join(DATA, "real_photos", condition)), GridFinderOptions(target=SHEET)
    if source == "raster":
        p = raster_photo(rows, cols, RASTER_CONDITIONS[condition], rng=seed)
        return p.image, GridFinderOptions(target=p.target)
    cond = PHOTO_CONDITIONS[condition]
    p = grid_photo(rows, cols, cond, rng=seed)
    if cond.target is None and cond.dot_shape is None:
        return p.image, GridFinderOptions()
    t = cond.target if cond.target is not None else DominoTarget()
    if cond.dot_shape is not None:
        t = DominoTarget(t.tile_length_m, t.tile_width_m, t.dot_size_m, t.dot_polarity, cond.dot_shape)
    return p.image, GridFinderOptions(target=t)


def _answer(case) -> dict:
    _, source, condition, rows, cols, seed = case
    image, options = _photo(source, condition, rows, cols, seed)
    det = find_grid(image, rows, cols, options=options)
    if not det.found:
        return {"found": False, "reason_start": " ".join(str(det.reason).split()[:4])}
    return {
        "found": True,
        "points_px": np.round(det.points_px, 5).tolist(),
        "doubtful": [bool(x) for x in det.doubtful],
    }


def _pins() -> dict:
    with open(PINS, encoding="utf-8") as fh:
        return json.load(fh)


def _versions() -> dict:
    import cv2

    return {"numpy": np.__version__, "opencv": cv2.__version__}


def test_every_case_is_pinned():
    assert sorted(k for k in _pins() if k != WRITTEN_WITH) == sorted(c[0] for c in CASES)


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_the_finder_gives_the_pinned_answer(case):
    want = _pins()[case[0]]
    got = _answer(case)
    assert got["found"] == want["found"], got
    if not want["found"]:
        assert got["reason_start"] == want["reason_start"]
        return
    err = np.abs(np.asarray(got["points_px"]) - np.asarray(want["points_px"])).max()
    same_numpy = _pins().get(WRITTEN_WITH, {}).get("numpy") == np.__version__
    tol = CENTRE_TOL_PX if same_numpy or case[1] != "raster" else RASTER_OTHER_NUMPY_TOL_PX
    assert err <= tol, f"centres moved by up to {err:.2e} px"
    assert got["doubtful"] == want["doubtful"]


if __name__ == "__main__" and "--write" in sys.argv:
    out = {WRITTEN_WITH: _versions(), **{case[0]: _answer(case) for case in CASES}}
    with open(PINS, "w", encoding="utf-8") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    print(f"wrote {len(out)} pins to {PINS}: {sum(v['found'] for k, v in out.items() if k != WRITTEN_WITH)} found")
