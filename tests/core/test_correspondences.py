"""Grid correspondences: the finder's order vs. the survey's, mirror rejection, 180-degree twins."""

import re

import numpy as np
import pytest

from domino_grid.core.calib.correspondences import direct_correspondences, grid_symmetries, resolve_grid_correspondences
from domino_grid.core.errors import AmbiguityError, DegenerateViewError
from domino_grid.core.sim.synthetic import add_pixel_noise, random_oblique_view

IMG = (640, 480)
PIX = (0.0074, 0.0074)
SIGMA_PX = 0.2


def _view(seed, rows=6, cols=8):
    rng = np.random.default_rng(seed)
    v = random_oblique_view(rng, rows=rows, cols=cols, distance_range_m=(3.0, 7.0), kappa1_range_per_mm2=(0.0, 0.005))
    return v, add_pixel_noise(v.points_px, SIGMA_PX, rng)


def _as_finder(v, uv, sym_idx):
    """Reorder the true pixels as a finder whose grid order is symmetry ``sym_idx`` of the survey's."""
    name, rc = grid_symmetries(v.grid.rows, v.grid.cols)[sym_idx]
    return name, rc, uv[rc[:, 0] * v.grid.cols + rc[:, 1]]


def _resolve(v, finder_uv, **kw):
    return resolve_grid_correspondences(
        v.grid, finder_uv, image_size_wh=IMG, pixel_size_mm=PIX, focal_length_mm=6.0, **kw
    )


def test_symmetry_counts():
    assert len(grid_symmetries(4, 6)) == 4
    assert len(grid_symmetries(4, 4)) == 8
    for _, rc in grid_symmetries(3, 3):  # each is a permutation of the grid
        assert len({tuple(x) for x in rc}) == 9


@pytest.mark.parametrize("rows, cols, sym_idx", [(6, 8, i) for i in range(4)] + [(4, 4, i) for i in range(8)])
def test_hint_resolves_every_finder_order(rows, cols, sym_idx):
    v, uv = _view(10 + sym_idx, rows, cols)
    name, rc, finder_uv = _as_finder(v, uv, sym_idx)
    hint = v.camera.position_m + np.array([0.8, -0.6, 0.5])  # metres off is fine
    c = _resolve(v, finder_uv, position_hint_m=hint)
    assert c.decided_by in ("position_hint", "unique")
    assert c.ordering == name
    np.testing.assert_allclose(c.points_world_m, v.points_world_m[rc[:, 0] * cols + rc[:, 1]], atol=1e-12)
    np.testing.assert_array_equal(c.grid_rc, rc)
    np.testing.assert_allclose(c.camera_position_m, v.camera.position_m, atol=0.3)


def test_mirrors_rejected_and_twins_named():
    v, uv = _view(3)
    _, _, finder_uv = _as_finder(v, uv, 0)
    with pytest.raises(AmbiguityError) as e:
        _resolve(v, finder_uv)
    msg = str(e.value)
    positions = [np.array(p.split(", "), dtype=float) for p in re.findall(r"\(([-\d., ]+)\) m", msg)]
    assert len(positions) == 2  # the 2 mirrored assignments were rejected
    true = v.camera.position_m
    twin = np.array([-true[0], -true[1], true[2]])  # the grid is centred at the origin
    dist = sorted(min(np.linalg.norm(p - q) for p in positions) for q in (true, twin))
    assert dist[1] < 0.2
    assert "position_hint_m" in msg and "leftmost_dot" in msg


def test_leftmost_dot_chooses():
    v, uv = _view(4)
    name, rc, finder_uv = _as_finder(v, uv, 3)
    k = int(np.argmin(uv[:, 0]))  # the survey dot imaged left-most
    leftmost = (k // v.grid.cols, k % v.grid.cols)
    c = _resolve(v, finder_uv, leftmost_dot_rc=leftmost)
    assert c.decided_by == "leftmost_dot" and c.ordering == name
    np.testing.assert_allclose(c.points_world_m, v.points_world_m[rc[:, 0] * v.grid.cols + rc[:, 1]], atol=1e-12)


def test_hint_and_leftmost_disagree():
    v, uv = _view(5)
    _, _, finder_uv = _as_finder(v, uv, 0)
    k_left = int(np.argmin(uv[:, 0]))
    # the antipode of the true left-most dot: leftmost_dot then picks the 180-degree twin
    twin_rc = (v.grid.rows - 1 - k_left // v.grid.cols, v.grid.cols - 1 - k_left % v.grid.cols)
    with pytest.raises(AmbiguityError, match="fix one of them"):
        _resolve(v, finder_uv, position_hint_m=v.camera.position_m, leftmost_dot_rc=twin_rc)


def test_hint_equidistant_is_ambiguous():
    v, uv = _view(6)
    _, _, finder_uv = _as_finder(v, uv, 0)
    above_centre = np.array([0.0, 0.0, v.camera.position_m[2]])
    with pytest.raises(AmbiguityError, match="camera positions"):
        _resolve(v, finder_uv, position_hint_m=above_centre)


def test_missing_dots_are_dropped():
    v, uv = _view(7)
    name, rc, finder_uv = _as_finder(v, uv, 1)
    finder_uv = finder_uv.copy()
    finder_uv[[0, 5, 20]] = np.nan
    c = _resolve(v, finder_uv.reshape(-1, 1, 2), position_hint_m=v.camera.position_m)  # OpenCV 4.x shape
    keep = np.setdiff1d(np.arange(v.grid.n_points), [0, 5, 20])
    assert len(c.points_px) == len(keep)
    np.testing.assert_array_equal(c.finder_idx, keep)
    np.testing.assert_allclose(c.points_world_m, v.points_world_m[rc[keep, 0] * v.grid.cols + rc[keep, 1]])


def test_too_few_dots_found():
    v, uv = _view(8, 3, 3)
    uv = uv.copy()
    uv[:5] = np.nan
    with pytest.raises(DegenerateViewError, match="3x3"):
        _resolve(v, uv)


def test_wrong_point_count():
    v, uv = _view(9)
    with pytest.raises(ValueError, match="rows \\* cols"):
        _resolve(v, uv[:-1])


def test_direct_correspondences_drop_nan():
    v, uv = _view(2)
    P = v.points_world_m.copy()
    P[4] = np.nan
    uv = uv.copy()
    uv[9] = np.nan
    c = direct_correspondences(P, uv)
    assert c.decided_by == "given" and len(c.points_px) == v.grid.n_points - 2
    assert 4 not in c.finder_idx and 9 not in c.finder_idx


def test_straight_down_view_needs_leftmost_dot():
    """Looking straight down the 180-degree twins share one position: only leftmost_dot decides."""
    from domino_grid.core.sim.synthetic import oblique_camera_looking_at
    from domino_grid.core.target import GridSpec

    grid = GridSpec(4, 6, (-1.275, -0.573), (0.0, 0.382), (0.510, 0.0))
    cam = oblique_camera_looking_at(
        (0, 0, 0), distance_m=4.5, elevation_deg=90.0, azimuth_deg=20.0, kappa1_per_mm2=0.003
    )
    uv = add_pixel_noise(cam.project(grid.points_world_m()), SIGMA_PX, 1)
    kw = dict(image_size_wh=IMG, pixel_size_mm=PIX, focal_length_mm=6.0)
    with pytest.raises(AmbiguityError, match="cannot tell them apart"):
        resolve_grid_correspondences(grid, uv, position_hint_m=cam.position_m + 0.3, **kw)
    k = int(np.argmin(uv[:, 0]))
    c = resolve_grid_correspondences(grid, uv, leftmost_dot_rc=(k // 6, k % 6), **kw)
    assert c.ordering == "as surveyed" and c.decided_by == "leftmost_dot"
