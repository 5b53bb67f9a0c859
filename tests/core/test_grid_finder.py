"""Grid finder (core/detect/grid_finder.py) and its synthetic photos (core/sim/synthetic/images.py).

All images come from core.sim.synthetic; seeds are explicit. Tolerances are derived in comments
from the injected noise and the renderer's own accuracy.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from domino_grid.core.detect.grid_finder import (
    GridDetection,
    GridFinderOptions,
    canonical_grid_order,
    find_grid,
    load_image,
)
from domino_grid.core.errors import InputError
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS as CONDITIONS
from domino_grid.core.sim.synthetic import FloorScene, dotted_grid_scene, grid_photo, render_floor
from domino_grid.core.sim.synthetic.occlusion import cover_part_of_dot
from domino_grid.core.sim.synthetic.views import oblique_camera_looking_at
from domino_grid.core.target import GridSpec

# ----------------------------------------------------------------------------------- helpers


def _symmetries(T: np.ndarray):
    """The orderings of an R x C grid the finder may legitimately return (calibration resolves them)."""
    out = [T, T[::-1], T[:, ::-1], T[::-1, ::-1]]
    if T.shape[0] == T.shape[1]:
        out += [np.transpose(t, (1, 0, 2)) for t in out]
    return out


def _errors(det: GridDetection, photo) -> np.ndarray:
    """(R, C) distances px between the finder's dots and the truth, best symmetry."""
    T = photo.points_px.reshape(photo.rows, photo.cols, 2)
    P = det.points_px.reshape(det.rows, det.cols, 2)
    best = None
    for t in _symmetries(T):
        if t.shape != P.shape:
            continue
        e = np.linalg.norm(t - P, axis=2)
        if best is None or e.max() < best.max():
            best = e
    return best


_PHOTOS: dict = {}


def photo(name: str, rows: int, cols: int, seed: int):
    key = (name, rows, cols, seed)
    if key not in _PHOTOS:
        _PHOTOS[key] = grid_photo(rows, cols, CONDITIONS[name], rng=seed)
    return _PHOTOS[key]


# ----------------------------------------------------------------------------------- renderer


def test_renderer_area_centroid_matches_projected_centre_frontal():
    """Straight down (no perspective), a dot's intensity centroid is its projected world centre.

    Interior pixels are exact and outline pixels take 64 jittered samples: coverage error per
    edge pixel <= 0.5 * 8**-1.5 ~ 0.02, averaged over ~100 edge pixels of a ~40 px dot, moves
    the centroid by < 0.005 px; 0.01 px leaves margin.
    """
    grid = GridSpec(2, 2, (-0.255, -0.191), (0.0, 0.382), (0.510, 0.0))
    boards, dots, _ = dotted_grid_scene(grid)
    cam = oblique_camera_looking_at((0.013, 0.007, 0.0), distance_m=4.0, elevation_deg=90.0, azimuth_deg=17.0)
    scene = FloorScene(dots_m=dots, boards_m=boards, dot_level=1.0, board_level=0.0, floor_contrast=0.0)
    img = render_floor(cam, scene, rng=1, supersample=8).astype(float)
    truth = cam.project(np.column_stack([dots.mean(axis=1), np.zeros(len(dots))]))
    n, lab = cv2.connectedComponents((img > 0.5).astype(np.uint8))
    yy, xx = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
    for u, v in truth:
        region = cv2.dilate((lab == lab[int(round(v)), int(round(u))]).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        w = img * region
        c = np.array([(w * xx).sum(), (w * yy).sum()]) / w.sum()
        assert np.allclose(c, (u, v), atol=0.01)


def test_grid_photo_truth_is_projection_of_world_centres():
    p = photo("clean", 3, 4, 11)
    world = p.grid.points_world_m()
    assert np.allclose(p.points_px, p.camera.project(world), atol=1e-9)
    assert p.image.shape == (480, 640) and p.image.dtype == np.uint8
    # reproducible
    q = grid_photo(3, 4, CONDITIONS["clean"], rng=11)
    assert np.array_equal(p.image, q.image)


# ----------------------------------------------------------------------------------- detection


@pytest.mark.parametrize("rows,cols,seed", [(4, 6, 1), (3, 3, 2), (6, 8, 3), (5, 5, 4)])
def test_finds_clean_grids_sub_pixel(rows, cols, seed):
    """Clean 640 x 480 renders (noise sigma 0.002-0.004 of full scale, box-filtered pixels).

    Noise-limited precision of a rectified centroid: sigma_noise * sqrt(sum o^2) / sum m ~
    0.004 * sqrt(1200 * 100) / (0.8 * 400) ~ 0.005 px for a 20 px dot; renderer bias < 0.005 px
    (test above). Observed RMS ~0.008 px; the bounds (0.03 px RMS, the brief's target, and
    0.08 px max) leave 3-4x margin.
    """
    p = photo("clean", rows, cols, seed)
    det = find_grid(p.image, rows, cols)
    assert det.found, det.reason
    assert det.points_px.shape == (rows * cols, 2) and det.quality.shape == (rows * cols,)
    e = _errors(det, p)
    assert np.sqrt(np.mean(e**2)) < 0.03
    assert e.max() < 0.08
    assert np.all((det.quality > 0) & (det.quality <= 1))
    assert det.reason is None and det.diagnostics.time_s > 0


def test_refinement_beats_region_centroids_under_perspective():
    """The paper's region centroids are biased (< 1 px per the paper); refinement removes it."""
    p = photo("clean", 4, 4, 7)
    coarse = find_grid(p.image, 4, 4, options=GridFinderOptions(refine=False))
    fine = find_grid(p.image, 4, 4)
    assert coarse.found and fine.found
    rms_c = np.sqrt(np.mean(_errors(coarse, p) ** 2))
    rms_f = np.sqrt(np.mean(_errors(fine, p) ** 2))
    assert rms_f < 0.25 * rms_c


def test_dark_dots_both_auto_and_forced():
    p = photo("dark_dots", 4, 5, 21)
    for pol in ("auto", "dark"):
        det = find_grid(p.image, 4, 5, options=GridFinderOptions(polarity=pol))
        assert det.found, det.reason
        assert det.diagnostics.polarity == "dark"
        assert _errors(det, p).max() < 0.1
    wrong = find_grid(p.image, 4, 5, options=GridFinderOptions(polarity="light"))
    assert not wrong.found and wrong.reason


@pytest.mark.parametrize(
    "name,rows,cols,seed",
    [
        ("clutter30", 4, 6, 31),
        ("blur", 5, 6, 32),
        ("grazing", 4, 5, 33),
        ("distortion", 6, 7, 34),
        ("jpeg", 4, 6, 35),
        ("textured_floor", 4, 6, 36),
        ("textured_floor", 6, 8, 37),
        ("textured_floor", 3, 5, 38),
    ],
)
def test_hard_conditions_found_and_never_wrong(name, rows, cols, seed):
    """Found, and every dot within 1 px of the truth (a wrong grid would be off by a pitch)."""
    p = photo(name, rows, cols, seed)
    det = find_grid(p.image, rows, cols)
    assert det.found, det.reason
    assert _errors(det, p).max() < 1.0


def test_the_wood_floor_has_planks_grain_and_joints():
    """The ``textured_floor`` condition's floor (``floor_pattern="wood"``): read on a 1 mm world
    grid, its texture runs along one direction (planks and grain: the structure tensor's
    eigenvalues differ > 5x; the concrete floor's cloudy speckle is isotropic, < 2x), varies by
    about its contrast (relative std 0.2-0.6 of ``floor_contrast``: half plank level, half
    grain, each uniform-ish in [-1, 1]) and has dark joints (1.5 mm wide, 60 % deep: > 0.5 % of
    the points below 0.6 of the mean level); an unknown pattern is refused."""
    from domino_grid.core.sim.synthetic import images

    Y, X = np.mgrid[0:1000, 0:1000].astype(np.float32) * 1e-3
    ratios = {}
    for pattern in ("wood", "concrete"):
        scene = FloorScene(
            np.zeros((0, 4, 2)), np.zeros((0, 4, 2)), floor_contrast=0.6, floor_seed=5, floor_pattern=pattern
        )
        rad = images._floor_radiance(scene, X, Y)
        gy, gx = np.gradient(cv2.GaussianBlur(rad, (0, 0), 2.0))
        T = np.array([[np.mean(gx * gx), np.mean(gx * gy)], [np.mean(gx * gy), np.mean(gy * gy)]])
        ev = np.linalg.eigvalsh(T)
        ratios[pattern] = ev[1] / ev[0]
        if pattern == "wood":
            rel = rad.std() / rad.mean()
            assert 0.2 * 0.6 < rel < 0.6 * 0.6, rel
            assert np.mean(rad < 0.6 * rad.mean()) > 0.005
    assert ratios["wood"] > 5.0 and ratios["concrete"] < 2.0, ratios
    with pytest.raises(ValueError, match="floor_pattern"):
        images._floor_radiance(FloorScene(np.zeros((0, 4, 2)), np.zeros((0, 4, 2)), floor_pattern="carpet"), X, Y)


def test_low_contrast_far_dots_are_completed_from_the_lattice(monkeypatch):
    """Low contrast (board 0.25-0.40, dots 1.25-1.45 x brighter, noise 0.6-1.2 %), a 7 x 8 grid
    whose far row and column (dots of a few px next to the bright floor) pass no threshold
    level: 44 of 56 dots form the lattice, the other 12 are read at their predicted positions.

    Tolerance: the centroid noise of a ~6 px dot at 1.2 % noise and ~10 % contrast is
    ~0.012 * sqrt(36 * 9) / (0.3 * 36) ~ 0.02 px per axis; the low-contrast benchmark RMS is
    0.06 px; 0.5 px max leaves margin and is far below the pitch a wrong grid would show.
    Without completion, the same photo gives no grid (the step is what finds them).
    """
    p = photo("low_contrast", 7, 8, 10018)
    det = find_grid(p.image, 7, 8)
    assert det.found, det.reason
    assert _errors(det, p).max() < 0.5
    import domino_grid.core.detect.production as production

    monkeypatch.setattr(production, "_complete_partial", lambda *a, **k: None)
    assert not find_grid(p.image, 7, 8).found


def test_completion_does_not_invent_a_hidden_dot():
    """The same photo with one far dot painted over with the board's level (the median of a
    ring around it): the lattice cannot be completed and no grid is returned."""
    p = photo("low_contrast", 7, 8, 10018)
    img = p.image.copy()
    T = p.points_px.reshape(7, 8, 2)
    corner = min(((0, 0), (0, 7), (6, 0), (6, 7)), key=lambda rc: T[rc][1])  # the farthest corner (top)
    k = corner[0] * 8 + corner[1]
    quad = p.dot_corners_px[k]
    c = quad.mean(axis=0)
    big = np.rint(c + 1.8 * (quad - c)).astype(np.int32)  # the dot and its blurred edge
    ring = np.rint(c + 2.6 * (quad - c)).astype(np.int32)
    m_dot = np.zeros(img.shape[:2], np.uint8)
    cv2.fillConvexPoly(m_dot, big, 1)
    m_ring = np.zeros_like(m_dot)
    cv2.fillConvexPoly(m_ring, ring, 1)
    m_ring &= ~m_dot.astype(bool)
    img[m_dot > 0] = np.median(img[m_ring > 0])
    det = find_grid(img, 7, 8)
    assert not det.found and det.reason


def test_one_lost_dot_does_not_hide_the_others_fit():
    """A 3 x 8 low-contrast grid whose corner dot the first refinement loses to the board's
    corner (7.5 px off): the misfit search leaves it out of the model (a fit over all dots put
    six good dots past 1 px), restarts it from the model and refines again."""
    p = photo("low_contrast", 3, 8, 10045)
    det = find_grid(p.image, 3, 8)
    assert det.found, det.reason
    assert _errors(det, p).max() < 0.5


def test_refinement_that_has_not_settled_is_iterated_or_refused(monkeypatch):
    """A grazing 3 x 3 grid whose near dots (~75 x 40 px) start 22 px (0.15 cell) off their
    centres (region centroids of partial threshold regions): one coarse and one fine iteration
    leave a dot moving 10 px per iteration and the grid off by up to 2.6 px, yet within 1 px of
    the camera model (0.49 px RMS), which the model check alone accepted.

    The refinement must settle (no dot moving > 1.5 px on its last iteration): with the extra
    fine iterations it does and the grid is right (tolerance: grazing benchmark RMS 0.03 px,
    0.5 px max leaves margin and is 5x below the 2.6 px of the unsettled grid); without them
    the unsettled grid must be refused, never returned.
    """
    import domino_grid.core.detect.refine as refine

    p = photo("grazing", 3, 3, 10072)
    det = find_grid(p.image, 3, 3)
    assert det.found, det.reason
    assert _errors(det, p).max() < 0.5
    monkeypatch.setattr(refine, "_REFINE_EXTRA_ITERATIONS", 0)
    det = find_grid(p.image, 3, 3)
    assert not det.found and "did not settle" in det.reason


def test_sixteen_bit_and_colour_inputs_give_the_same_grid(tmp_path):
    p = photo("clean", 4, 5, 41)
    base = find_grid(p.image, 4, 5)
    img16 = p.image.astype(np.uint16) * 257
    path = str(tmp_path / "g16.png")
    assert cv2.imwrite(path, img16)
    loaded = load_image(path)
    assert loaded.dtype == np.uint16
    det16 = find_grid(loaded, 4, 5)
    bgr = np.repeat(p.image[:, :, None], 3, axis=2)
    bgra = np.concatenate([bgr, np.full_like(p.image[:, :, None], 255)], axis=2)
    for det in (det16, find_grid(bgr, 4, 5), find_grid(bgra, 4, 5), find_grid(p.image.astype(np.float64), 4, 5)):
        assert det.found
        assert np.allclose(det.points_px, base.points_px, atol=1e-3)


def test_large_image_is_detected_downscaled_and_refined_at_full_resolution():
    cond = CONDITIONS["size_4000x3000"].replace(image_size_wh=(2400, 1800), supersample=4)
    p = grid_photo(4, 5, cond, rng=51)
    det = find_grid(p.image, 4, 5)
    assert det.found, det.reason
    assert det.diagnostics.work_scale > 2.0
    # blur 0.8-2 px at this size: rectified centroids stay well below 0.2 px
    assert np.sqrt(np.mean(_errors(det, p) ** 2)) < 0.2


# ----------------------------------------------------------------------------------- order


def test_order_is_leftmost_corner_then_the_edge_with_cols_dots():
    p = photo("clean", 3, 5, 61)
    det = find_grid(p.image, 3, 5)
    G = det.points_rc_px()
    corners = np.array([G[0, 0], G[0, -1], G[-1, 0], G[-1, -1]])
    assert np.argmin(corners[:, 0]) == 0  # (0, 0) is the left-most corner
    # row 0 is the edge of 5 dots: consecutive row-0 dots are one column step apart
    T = p.points_px.reshape(3, 5, 2)
    assert any(np.allclose(G, t, atol=0.5) for t in _symmetries(T))


def test_canonical_order_square_grid_rule_and_idempotence():
    rng = np.random.default_rng(5)
    G = np.stack(np.meshgrid(np.arange(4) * 30.0 + 100, np.arange(4) * 20.0 + 50), axis=-1)
    # rotate by 30 degrees so that the rule is not tied
    a = np.radians(30)
    Rm = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    G = G @ Rm.T
    outs = [canonical_grid_order(t) for t in _symmetries(G)]
    for o in outs:
        assert np.allclose(o, outs[0])
    o = outs[0]
    corners = [o[0, 0], o[0, -1], o[-1, 0], o[-1, -1]]
    assert np.argmin([c[0] for c in corners]) == 0
    d_row, d_col = o[0, -1] - o[0, 0], o[-1, 0] - o[0, 0]
    assert abs(np.arctan2(d_row[1], d_row[0])) <= abs(np.arctan2(d_col[1], d_col[0]))
    assert np.allclose(canonical_grid_order(o), o)
    del rng


# ----------------------------------------------------------------------------------- failures


def test_partial_grid_reports_dots_outside_the_photo():
    p = photo("clean", 4, 5, 71)
    # cut the photo just past the right-most column of dots' centres
    u_cut = int(np.sort(p.points_px[:, 0])[-4]) - 2
    cropped = np.ascontiguousarray(p.image[:, :u_cut])
    det = find_grid(cropped, 4, 5)
    assert not det.found
    assert det.reason.startswith("found ") and " of 20 dots" in det.reason
    assert "outside the photo" in det.reason
    assert det.diagnostics.partial_points_px.shape[1] == 2 and len(det.diagnostics.partial_points_px) >= 4


def test_larger_lattice_is_ambiguous_not_a_guess():
    p = grid_photo(3, 4, CONDITIONS["extra_tiles"], rng=81)  # 5 x 4 dots visible, 3 x 4 asked
    det = find_grid(p.image, 3, 4)
    assert not det.found
    assert det.reason.startswith("several 3x4 grids fit: crop or cover the extra tiles")
    # asking for a smaller grid than shown is ambiguous too
    q = photo("clean", 4, 5, 82)
    det2 = find_grid(q.image, 3, 3)
    assert not det2.found and det2.reason.startswith("several 3x3 grids fit")


def test_dots_of_another_size_are_not_the_target():
    """The found dots must be the target's squares (half-extents 0.21 x 0.28 of a cell here)."""
    from domino_grid.core.target import DominoTarget

    p = photo("clean", 4, 5, 84)
    det = find_grid(p.image, 4, 5, options=GridFinderOptions(target=DominoTarget(dot_size_m=0.12)))
    assert not det.found and det.reason.startswith("the regions found are not the target's dots")
    assert find_grid(p.image, 4, 5).found


def test_asking_for_more_dots_than_shown():
    p = photo("clean", 4, 5, 83)
    det = find_grid(p.image, 5, 6)
    assert not det.found
    assert det.reason.startswith("found 20 of 30 dots")


@pytest.mark.parametrize(
    "image,fragment",
    [
        (np.zeros((0, 0), np.uint8), "empty"),
        (np.zeros((480, 640), np.uint8), "constant"),
        (np.full((480, 640), 7.5, np.float32), "constant"),
        (np.full((480, 640), np.nan), "no finite pixel"),
        (np.zeros((5, 4), np.uint8), "too small"),
        (np.zeros((10, 10, 10, 3), np.uint8), "shape"),
        (np.array([["a", "b"]]), "data type"),
        (None, "data type"),
    ],
)
def test_degenerate_inputs_answer_with_a_reason(image, fragment):
    det = find_grid(image, 3, 3)
    assert not det.found and fragment in det.reason
    assert det.points_px.shape == (0, 2)


def test_no_dot_sized_region():
    yy, xx = np.mgrid[0:480, 0:640]
    ramp = ((xx + yy) / (480 + 640) * 255).astype(np.uint8)  # smooth: nothing dot-like
    det = find_grid(ramp, 4, 4)
    assert not det.found and det.reason.startswith("no region of dot size: check polarity")


def test_nan_pixels_are_tolerated():
    p = photo("clean", 4, 5, 91)
    img = p.image.astype(np.float32)
    img[:20, :20] = np.nan  # a corner far from the grid
    det = find_grid(img, 4, 5)
    assert det.found and _errors(det, p).max() < 0.1


def test_random_inputs_never_crash():
    rng = np.random.default_rng(123)
    for shape, dtype in [
        ((480, 640), np.uint8),
        ((200, 300, 3), np.uint8),
        ((64, 64), np.uint16),
        ((100, 120), np.float64),
        ((13, 700), np.uint8),
    ]:
        if np.issubdtype(dtype, np.integer):
            a = rng.integers(0, np.iinfo(dtype).max, size=shape, dtype=dtype)
        else:
            a = rng.normal(size=shape)
        det = find_grid(a, 3, 4)
        assert isinstance(det, GridDetection)
        assert not det.found and det.reason


def test_bad_usage_raises_input_error():
    img = np.zeros((64, 64), np.uint8)
    with pytest.raises(InputError, match="at least 2 rows"):
        find_grid(img, 1, 5)
    with pytest.raises(InputError, match="integers"):
        find_grid(img, 2.5, 5)
    with pytest.raises(InputError, match="polarity"):
        GridFinderOptions(polarity="grey")
    with pytest.raises(InputError, match="threshold"):
        GridFinderOptions(threshold_method="fixed")
    with pytest.raises(InputError, match="dot_size_range_px"):
        GridFinderOptions(dot_size_range_px=(10, 5))


# ----------------------------------------------------------------------------------- files


def test_load_image_errors_name_the_file(tmp_path):
    missing = tmp_path / "nope.png"
    with pytest.raises(InputError, match="nope.png: image file not found"):
        load_image(missing)
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"\x89PNG\r\n\x1a\n this is not a PNG")
    with pytest.raises(InputError, match=r"corrupt.png: cannot decode the image \(cv2.imread returns None\)"):
        load_image(corrupt)
    empty = tmp_path / "empty.jpg"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="empty"):
        load_image(empty)
    with pytest.raises(InputError, match="folder"):
        load_image(tmp_path)


def test_load_image_keeps_jpeg_colour(tmp_path):
    p = photo("jpeg", 4, 6, 35)
    path = str(tmp_path / "c.png")
    cv2.imwrite(path, p.image)
    img = load_image(path)
    assert img.shape == p.image.shape and img.dtype == np.uint8


# ----------------------------------------------------------------------------------- paper


def test_paper_method_on_a_simple_case():
    """Olsen & Hoover's finder: region centroids, so within 1 px (the paper's bound), not 0.03."""
    p = photo("clean", 4, 5, 101)
    cor = p.dot_corners_px
    area = 0.5 * np.abs(
        np.sum(cor[:, :, 0] * np.roll(cor[:, :, 1], -1, 1) - np.roll(cor[:, :, 0], -1, 1) * cor[:, :, 1], axis=1)
    )
    opts = GridFinderOptions(
        method="paper", polarity="light", dot_size_range_px=(np.sqrt(0.5 * area.min()), np.sqrt(2.0 * area.max()))
    )
    det = find_grid(p.image, 4, 5, options=opts)
    assert det.found, det.reason
    assert det.diagnostics.method == "paper" and len(det.diagnostics.thresholds) == 1
    assert _errors(det, p).max() < 1.0
    assert not find_grid(np.zeros((480, 640), np.uint8), 4, 5, options=opts).found


def test_to_dict_follows_the_contract():
    p = photo("clean", 3, 4, 111)
    d = find_grid(p.image, 3, 4).to_dict(image="photos/x.png")
    assert set(d) == {
        "format",
        "image",
        "rows",
        "cols",
        "found",
        "points_px",
        "time_s",
        "reason",
        "sigma_px",
        "doubtful",
        "noise_px",
        "lens_kappa1",
    }
    assert d["format"] == "domino-grid/1" and d["found"] is True and len(d["points_px"]) == 12
    assert d["reason"] is None


def test_fast_numerics_match_numpy_and_the_block_fits():
    """The overhead-free helpers behind the 640 x 480 speed (homography application, unique
    3 x 3 blocks, growth weight table) give numpy's answers: to float64
    round-off (1e-12 relative; 1e-10 for fits whose matrix products have other shapes) where the
    arithmetic is reordered, exactly where it is not."""
    from domino_grid.core.detect import lattice
    from domino_grid.core.detect import numerics as gf

    rng = np.random.default_rng(7)
    H = rng.normal(size=(30, 3, 3))
    H[:, 2, :2] *= 1e-3
    H[:, 2, 2] = 1.0
    pts = rng.normal(size=(30, 3, 2)) * 50.0
    q = np.einsum("fij,fkj->fki", H, np.concatenate([pts, np.ones((30, 3, 1))], axis=2))
    np.testing.assert_allclose(gf._apply(H, pts), q[..., :2] / q[..., 2:3], rtol=1e-12)
    np.testing.assert_allclose(gf._apply(H, pts[:, 0]), q[:, 0, :2] / q[:, 0, 2:3], rtol=1e-12)
    for R, C in ((3, 3), (4, 7), (8, 10), (2, 5)):
        W = gf._block_weights(R, C, 1, False)
        Wu, inv = gf._unique_block_weights(R, C, 1, False)
        assert np.array_equal(Wu[inv], W) and len(Wu) == max(R - 2, 1) * max(C - 2, 1)
        G = np.stack(np.meshgrid(np.arange(C) * 40.0, np.arange(R) * 31.0), axis=2) + rng.normal(size=(R, C, 2))
        lat = gf._grid_lattice(R, C)
        np.testing.assert_allclose(
            gf._local_homographies(G), gf._fit_homographies(lat, G.reshape(-1, 2), W), rtol=1e-10, atol=1e-12
        )
    table, stride, coords = lattice._grow_tables(21)
    a, b2 = rng.integers(0, 21, size=(2, 50)), rng.integers(0, 21, size=(2, 50))
    d2 = (a[0] - b2[0]) ** 2.0 + (a[1] - b2[1]) ** 2.0
    want = np.exp(-d2 * (1.0 / (2 * 1.5**2))) * (d2 <= 3.5**2)
    assert np.array_equal(table[(a[0] * stride + a[1]) - (b2[0] * stride + b2[1])], want)
    assert np.array_equal(coords[a[0] * stride + a[1]], np.column_stack([a[0], a[1]]) - 10.0)


# ----------------------------------------------------------------------------------- beyond the edge


@pytest.mark.parametrize(
    "name,rows,cols,seed",
    [("dark_beside", 3, 5, 1), ("dark_beside", 4, 3, 4), ("dark_beside", 3, 5, 5), ("light_floor", 4, 4, 3)],
)
def test_dark_wood_or_a_light_floor_beside_the_board_is_not_a_further_dot(name, rows, cols, seed):
    """A printed sheet (dots half the pitch) on a dark floor with dark objects at its edges, or a
    dark board on a floor as light as its dots: one step past the grid's edge the lattice
    position is dark wood (light floor) as dark (light) as a dot. These photos were refused as
    "several grids fit" before a further dot had to be a dot like the grid's (dot-sized,
    dot-shaped, with board beside it): now found, to the renders' accuracy (0.5 px: 10x the
    conditions' RMS)."""
    p = photo(name, rows, cols, seed)
    det = find_grid(p.image, rows, cols)
    assert det.found, det.reason
    assert _errors(det, p).max() < 0.5


def test_the_surround_shows_board_facing_the_grid_and_wood_along_the_edge():
    """tests/data/real_photos bumblebee2 left01 (dark wood right beyond the paper on every side):
    the surround of the rectified read (log of side level / centre level) is the grid dots'
    ~2.1 on all their sides, and at the positions one step beyond the grid ~1.2 on the side
    facing the grid (the paper margin) but ~0 on both sides along the edge (the wood)."""
    import os

    from domino_grid.core.detect import verify
    from domino_grid.core.detect.candidates import _to_gray
    from domino_grid.core.detect.numerics import _fit_homographies, _grid_lattice
    from domino_grid.core.detect.refine import _rectified_extents
    from domino_grid.core.target import DominoTarget

    path = os.path.join(os.path.dirname(__file__), "..", "data", "real_photos", "bumblebee2_square_stereo")
    img = load_image(os.path.join(path, "left01.jpg"))
    sheet = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")
    det = find_grid(img, 4, 3, options=GridFinderOptions(polarity="dark", target=sheet))
    assert det.found, det.reason
    _, allat, nref, Wt = verify._continuation_layout(4, 3)
    H = _fit_homographies(_grid_lattice(4, 3), det.points_px, Wt)
    *_, sur = _rectified_extents(_to_gray(img)[0].full(), H, allat, "dark", 0.01)
    assert np.all(sur[:nref] > 1.8)
    beyond = sur[nref:]
    facing = beyond[np.arange(14), np.r_[np.full(3, 3), np.full(3, 2), np.full(4, 1), np.full(4, 0)]]
    along = np.r_[beyond[:6, :2].max(axis=1), beyond[6:, 2:].max(axis=1)]
    assert np.all(facing > 0.9) and np.all(along < 0.3)
    assert verify._continuing_side(_to_gray(img)[0].full(), det.points_px.reshape(4, 3, 2), "dark", 0.01) is None


def test_extra_tiles_beyond_the_edge_still_continue_the_grid():
    """The same test on a true continuation (two more rows of tiles past the grid's last row)."""
    from domino_grid.core.detect.candidates import _to_gray
    from domino_grid.core.detect.verify import _continuing_side

    q = grid_photo(3, 4, CONDITIONS["extra_tiles"], rng=81)
    side = _continuing_side(_to_gray(q.image)[0].full(), q.points_px.reshape(3, 4, 2), "light", 0.005)
    assert side == "last-row"


# ----------------------------------------------------------------------------------- round dots


@pytest.mark.parametrize("rows,cols,seed", [(4, 5, 1), (6, 7, 2), (3, 3, 3)])
def test_round_dots_sub_pixel(rows, cols, seed):
    """Round dots (discs of dot_size_m diameter) told as round: the refinement's rectified
    centroid is the disc's centre (the projected ellipse's centroid is not: the homography
    removes that bias). Clean-condition noise as for squares, a little less area: the same
    0.03 px RMS bound (measured 0.013 px over 30 photos of round_dots, clutter included)."""
    from domino_grid.core.target import DominoTarget

    p = photo("round_dots", rows, cols, seed)
    det = find_grid(p.image, rows, cols, options=GridFinderOptions(target=DominoTarget(dot_shape="round")))
    assert det.found, det.reason
    e = _errors(det, p)
    assert np.sqrt(np.mean(e**2)) < 0.03 and e.max() < 0.1


def test_dot_shape_is_validated_and_read_from_the_survey(tmp_path):
    import json

    from domino_grid.core.io.survey import load_survey, survey_to_dict
    from domino_grid.core.target import DominoTarget

    with pytest.raises(InputError, match="dot_shape"):
        DominoTarget(dot_shape="oval")
    assert DominoTarget(dot_shape="round").dot_area_m2 == pytest.approx(np.pi * 0.108**2)
    survey = {
        "format": "domino-survey/1",
        "target": {"dot_size_m": 0.2, "dot_shape": "round"},
        "cameras": [
            {
                "name": "c",
                "points_px": [[0, 0], [1, 0], [0, 1], [1, 1]],
                "image_size_px": [640, 480],
                "pixel_size_mm": [0.0074, 0.0074],
                "grid": {"rows": 2, "cols": 2, "origin_m": [0, 0], "row_step_m": [0, 0.382], "col_step_m": [0.51, 0]},
            }
        ],
    }
    path = tmp_path / "s.json"
    path.write_text(json.dumps(survey))
    s = load_survey(path)
    assert s.target.dot_shape == "round" and survey_to_dict(s)["target"]["dot_shape"] == "round"
    survey["target"]["dot_shape"] = "oval"
    path.write_text(json.dumps(survey))
    with pytest.raises(InputError, match="dot_shape"):
        load_survey(path)


# ----------------------------------------------------------------------------------- doubtful dots


def _cover_part_of_a_dot(p, k: int, frac: float) -> np.ndarray:
    """The photo with the last ``frac`` of dot k (along its first edge) painted the board's level."""
    return cover_part_of_dot(p.image, p.dot_corners_px[k], frac)


def test_a_partly_hidden_dot_is_passed_on_flagged_not_refused():
    """A fifth of one dot hidden: its centre is 1.9 px off (beyond max(1 px, 3 % of the 42 px
    spacing), where the whole photo was refused before), yet 5 % of the spacing: the grid's
    identity is not in doubt. It is found, that dot flagged doubtful with a sigma of its own
    residual (~2 px), the others unflagged with the photo's own noise (~0.01 px)."""
    p = photo("clean", 4, 5, 41)
    det = find_grid(_cover_part_of_a_dot(p, 7, 0.2), 4, 5)
    assert det.found, det.reason
    e = np.min(np.linalg.norm(det.points_px[:, None] - p.points_px[None], axis=2), axis=1)
    assert det.doubtful.sum() == 1 and e[det.doubtful][0] > 1.0
    assert np.all(e[~det.doubtful] < 0.1)
    assert det.sigma_px[det.doubtful][0] > 1.0 and np.all(det.sigma_px[~det.doubtful] < 0.05)
    assert 0 < det.diagnostics.noise_px < 0.05 and det.diagnostics.n_doubtful == 1
    d = det.to_dict()
    k = int(np.flatnonzero(det.doubtful)[0])
    assert d["doubtful"] == [[k // 5, k % 5]] and len(d["sigma_px"]) == 20


@pytest.mark.parametrize("hidden", [(7,), (6, 13)])
def test_half_hidden_dots_are_doubtful_and_their_neighbours_read_as_on_the_whole_photo(hidden):
    """Half of a dot hidden moves its centre ~15 % of the spacing, past the topology tolerance
    (10 %; the whole photo was refused before): a lone misfit, its neighbours fitting, closer to
    its lattice position than a third of the spacing. It is passed on doubtful with a std that
    covers its error (missing where ``max_missing`` allows), and the others are refined again with it held at their prediction: read as
    well as on the whole photo (before, 0.06-0.07 px RMS against 0.009: the hidden dot bent their
    sample grids). With two such dots the noise behind the doubtful limit is measured again from
    the dots that fit (they inflated it to 1.3 px, so the second was neither flagged nor passed)."""
    p = photo("clean", 4, 5, 41)
    whole = find_grid(p.image, 4, 5)
    img = p.image
    for k in hidden:
        img = cover_part_of_dot(img, p.dot_corners_px[k], 0.5)
    det = find_grid(img, 4, 5)
    assert det.found, det.reason

    def errors(d):
        return np.min(np.linalg.norm(d.points_px[:, None] - p.points_px[None], axis=2), axis=1)

    e, e0 = errors(det), errors(whole)
    spacing = np.min(np.linalg.norm(np.diff(p.points_px.reshape(4, 5, 2), axis=1), axis=2))
    assert int(det.doubtful.sum()) == len(hidden)
    assert np.all(e[det.doubtful] > 0.1 * spacing)
    assert np.all(e[det.doubtful] <= 1.05 * det.sigma_px[det.doubtful])
    rms, rms0 = np.sqrt(np.mean(e[~det.doubtful] ** 2)), np.sqrt(np.mean(e0**2))
    assert rms < 1.5 * rms0, (rms, rms0)
    assert np.all(det.sigma_px[~det.doubtful] < 2.0 * np.max(whole.sigma_px))
    # where dots may be missing (the pipeline's default), a dot read that far off is missing
    holed = find_grid(img, 4, 5, options=GridFinderOptions(max_missing=2))
    assert holed.found and np.array_equal(holed.missing, det.doubtful) and not holed.doubtful.any()
    assert np.allclose(holed.points_px[~holed.missing], det.points_px[~det.doubtful], atol=0.02)


def test_more_dots_far_off_than_one_in_eight_put_the_grid_in_doubt():
    """Three half-hidden dots of 20 (one in eight of the grid may be a lone misfit): refused,
    saying which dot and by how much."""
    p = photo("clean", 4, 5, 41)
    img = p.image
    for k in (1, 8, 17):
        img = cover_part_of_dot(img, p.dot_corners_px[k], 0.5)
    det = find_grid(img, 4, 5)
    assert not det.found
    assert det.reason.startswith("the dots found do not fit one planar grid (dot ") and "% of the spacing" in det.reason


@pytest.mark.parametrize("seed", [1, 5, 9, 10])
def test_three_partly_hidden_dots_of_sixteen_are_each_flagged_with_a_std_that_covers_it(seed):
    """Three of a 4 x 4 grid's dots partly hidden (15-25 % of each, as bench/dot_weights.py
    hides them): nearly every dot's 3 x 3 block holds one, so the neighbours' predictions are
    bent, a good corner can have the largest residual, and a noise taken from every residual
    (0.5-0.8 px here) set a doubtful limit that passed the hidden dots unflagged at that std.
    The misfits are sought at the limit's floor first (the one that does not rest on the noise),
    each time leaving out the dot that lets the others fit best, or, where one at a time fails,
    the smallest set that does (seed 10); the noise then comes from the dots that fit. Each
    hidden dot is flagged, its std covering its error; no other dot is, and they keep the photo's
    noise (< 0.05 px)."""
    p = grid_photo(4, 4, CONDITIONS["clean"], rng=seed)
    rng = np.random.default_rng(seed)
    hidden = rng.choice(16, 3, replace=False)
    img = p.image
    for k in hidden:
        img = cover_part_of_dot(img, p.dot_corners_px[k], float(rng.uniform(0.15, 0.25)), edge=int(rng.integers(4)))
    det = find_grid(img, 4, 4)
    assert det.found, det.reason
    d = np.linalg.norm(det.points_px[:, None] - p.points_px[None], axis=2)
    e, is_hidden = d.min(axis=1), np.isin(d.argmin(axis=1), hidden)
    assert np.array_equal(det.doubtful, is_hidden)
    assert np.all(e[is_hidden] <= 1.05 * det.sigma_px[is_hidden]), (e[is_hidden], det.sigma_px[is_hidden])
    assert 0 < det.diagnostics.noise_px < 0.05 and np.all(det.sigma_px[~is_hidden] < 0.05)


@pytest.mark.parametrize("gap_px", [1, 5])
def test_a_dot_the_border_cuts_the_reading_of_is_doubtful_with_a_std_that_covers_it(gap_px):
    """Photos cut ``gap_px`` below the lowest dot. 1 px: the dots whose window (the dot and a rim of
    board) leaves the photo keep their coarse centre (0.1-3.5 px off on these); each such dot is
    flagged doubtful with a sigma_px that covers its error (before: 17 of 22 passed on at the
    photo's noise). 5 px: every dot is read whole and passed on, as in the whole photo (before,
    while the ring around the window also had to be inside, 38 of 40 photos kept a dot up to 3.7 px
    off, flagged, and even at 8 px 34 did)."""
    big = 0
    for seed in range(16):
        shot = grid_photo(4, 5, CONDITIONS["clean"], rng=seed)
        h = int(np.ceil(shot.dot_corners_px[..., 1].max() + gap_px))
        if h >= shot.image.shape[0]:
            continue
        g = find_grid(shot.image[:h], 4, 5)
        assert g.found, (seed, g.reason)
        off = np.min(np.linalg.norm(g.points_px[:, None] - shot.points_px[None], axis=2), axis=1)
        wide = off > 0.1
        big += int(wide.sum())
        assert np.all(g.doubtful[wide]) and np.all(off[wide] <= 3.0 * g.sigma_px[wide]), seed
    if gap_px == 1:
        assert big >= 5  # the case occurs
    else:
        assert big == 0
