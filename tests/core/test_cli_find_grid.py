"""`find-grid` command (commands/find_grid.py): JSON per docs/file_format.md, exit codes, atomic writes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from domino_grid.cli import main
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS, grid_photo

KEYS = {"format", "image", "rows", "cols", "found", "points_px", "time_s", "reason"}
# docs/file_format.md: per-dot std, the doubtful dots, the photo's noise and the lens the finder took
FOUND_KEYS = KEYS | {"sigma_px", "doubtful", "noise_px", "lens_kappa1"}


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    d = tmp_path_factory.mktemp("photos")
    out = {}
    for name, (r, c, seed) in {"a": (4, 5, 201), "b": (3, 4, 202)}.items():
        p = grid_photo(r, c, PHOTO_CONDITIONS["clean"], rng=seed)
        path = str(d / f"{name}.png")
        cv2.imwrite(path, p.image)
        out[name] = (path, p)
    corrupt = d / "corrupt.jpg"
    corrupt.write_bytes(b"\xff\xd8\xff\xe0 truncated")
    out["corrupt"] = (str(corrupt), None)
    return out


def test_one_image_prints_one_object(photos, capsys):
    path, p = photos["a"]
    assert main(["find-grid", path, "--rows", "4", "--cols", "5"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == FOUND_KEYS and d["format"] == "domino-grid/1" and d["image"] == path
    assert d["found"] is True and d["reason"] is None and len(d["points_px"]) == 20
    assert len(d["sigma_px"]) == 20 and d["doubtful"] == [] and 0 < max(d["sigma_px"]) < 0.1
    assert d["noise_px"] == pytest.approx(np.median(d["sigma_px"]), abs=1e-4) and d["lens_kappa1"] is None
    # the points are the truth up to the grid's symmetries (the finder's order)
    pts = np.array(d["points_px"])
    assert np.max(np.min(np.linalg.norm(pts[:, None] - p.points_px[None], axis=2), axis=1)) < 0.1


def test_several_images_give_a_list_and_exit_1_when_one_fails(photos, capsys):
    a, b = photos["a"][0], photos["b"][0]
    rc = main(["find-grid", a, b, "--rows", "4", "--cols", "5", "--polarity", "light"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 1 and isinstance(out, list) and [o["image"] for o in out] == [a, b]
    assert out[0]["found"] and not out[1]["found"]
    assert out[1]["points_px"] == [] and isinstance(out[1]["reason"], str) and out[1]["reason"]
    assert set(out[1]) == KEYS


def test_json_file_is_written_atomically(photos, tmp_path, capsys):
    path = photos["b"][0]
    target = tmp_path / "grid.json"
    target.write_text("old")
    assert main(["find-grid", path, "--rows", "3", "--cols", "4", "--json", str(target)]) == 0
    assert capsys.readouterr().out == ""
    d = json.loads(target.read_text())
    assert d["found"] and len(d["points_px"]) == 12
    assert sorted(os.listdir(tmp_path)) == ["grid.json"]  # no temporary file left behind


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["missing.png", "--rows", "4", "--cols", "5"], "missing.png: image file not found"),
        (["{corrupt}", "--rows", "4", "--cols", "5"], "cannot decode the image"),
        (["{a}", "--rows", "1", "--cols", "5"], "--rows and --cols must be >= 2"),
        (["{a}", "--rows", "x", "--cols", "5"], "invalid int value"),
        (["{a}", "--rows", "4"], "required: --cols"),
        (["{a}", "--rows", "4", "--cols", "5", "--json", "/nonexistent-dir/x.json"], "does not exist"),
    ],
)
def test_bad_usage_and_unreadable_images_exit_2_with_one_line(photos, capsys, args, fragment):
    args = [a.format(corrupt=photos["corrupt"][0], a=photos["a"][0]) for a in args]
    assert main(["find-grid", *args]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err


def test_module_entry_point_runs_in_a_subprocess(photos, tmp_path):
    path = photos["a"][0]
    out = tmp_path / "o.json"
    proc = subprocess.run(
        [sys.executable, "-m", "domino_grid", "find-grid", path, "--rows", "4", "--cols", "5", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=str(tmp_path),
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(out.read_text())["found"] is True


def test_tile_size_flags_find_a_grid_of_other_boards(tmp_path, capsys):
    from domino_grid.core.target import DominoTarget

    target = DominoTarget(tile_length_m=0.60, tile_width_m=0.60, dot_size_m=0.09)
    p = grid_photo(4, 4, PHOTO_CONDITIONS["clean"], rng=303, target=target)
    path = str(tmp_path / "square.png")
    cv2.imwrite(path, p.image)
    args = [
        "find-grid",
        path,
        "--rows",
        "4",
        "--cols",
        "4",
        "--tile-length-m",
        "0.6",
        "--tile-width-m",
        "0.6",
        "--dot-size-m",
        "0.09",
    ]
    assert main(args) == 0
    pts = np.array(json.loads(capsys.readouterr().out)["points_px"])
    assert np.max(np.min(np.linalg.norm(pts[:, None] - p.points_px[None], axis=2), axis=1)) < 0.1
    assert main(args[:-1] + ["0.35"]) == 2
    err = capsys.readouterr().err
    assert "--dot-size-m" in err and "pitch" in err and err.count("\n") == 1
    assert main(args[:6] + ["--tile-width-m", "-1"]) == 2
    assert "--tile-width-m" in capsys.readouterr().err


def test_the_parsers_choices_are_the_finders():
    """commands/find_grid.py keeps its choices without importing the finder (a refused flag needs no
    numpy / OpenCV): they must be the finder's and the target's own."""
    from domino_grid.commands import find_grid as command
    from domino_grid.core.detect import grid_finder
    from domino_grid.core.target import DOT_SHAPES, DominoTarget

    assert command.POLARITIES == grid_finder.POLARITIES
    assert command.METHODS == grid_finder.METHODS
    assert command.DOT_SHAPES == DOT_SHAPES
    d = DominoTarget()
    assert (command.TILE_LENGTH_M, command.TILE_WIDTH_M, command.DOT_SIZE_M) == (
        d.tile_length_m,
        d.tile_width_m,
        d.dot_size_m,
    )


def test_a_wide_lens_is_read_from_the_dots(tmp_path, capsys):
    """Through a barrel lens the grid JSON says which lens the finder's neighbour fits took (Tsai's
    kappa1 per half-diagonal squared, docs/file_format.md), within 0.015 of the camera's."""
    p = grid_photo(4, 5, PHOTO_CONDITIONS["distortion"], rng=1)
    path = str(tmp_path / "wide.png")
    cv2.imwrite(path, p.image)
    assert main(["find-grid", path, "--rows", "4", "--cols", "5"]) == 0
    d = json.loads(capsys.readouterr().out)
    h, w = p.image.shape[:2]
    want = p.camera.kappa1_per_mm2 * (np.hypot(w, h) / 2.0 * p.camera.pixel_size_mm[0]) ** 2
    assert set(d) == FOUND_KEYS and d["lens_kappa1"] == pytest.approx(want, abs=0.015)
    assert 0 < d["noise_px"] < 0.05
