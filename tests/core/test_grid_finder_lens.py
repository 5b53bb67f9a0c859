"""The grid finder's verification through the photo's lens (core/detect/verify.py ``_Lens``,
``_fit_lens``, ``_lens_behind_misfits``): the lens a photo's dots show, the noise it states through
a wide lens, and partly hidden dots through one.

All photos come from core.sim.synthetic, seeds explicit; tolerances in the docstrings.
"""

from __future__ import annotations

import numpy as np
import pytest

from domino_grid.core.detect.grid_finder import GridFinderOptions, find_grid
from domino_grid.core.sim.synthetic import PHOTO_CONDITIONS as CONDITIONS
from domino_grid.core.sim.synthetic import FloorScene, dotted_grid_scene, grid_photo, render_floor
from domino_grid.core.sim.synthetic.occlusion import cover_part_of_dot


def test_through_a_wide_lens_the_neighbour_fits_see_the_lens_and_the_noise_is_the_dots_own():
    """A barrel lens bends a 3 x 3 block beyond its homography (0.3-1.5 px on the true centres of
    these photos; the last one a pincushion), which the noise took for the dots' (0.1-0.3 px, against 0.04-0.08 px of error
    per axis). The neighbour fits go through the photo's radial lens (core.detect.verify._fit_lens):
    its kappa1, found from the dots alone, is the camera's, and the noise falls to the dots' own;
    the dots are then read again through that lens (core.detect.refine._refine), so their error
    is that noise too.
    Without a lens none is taken, on a clean photo or a noisy one."""
    pincushion = CONDITIONS["distortion"].replace(kappa1_range_per_mm2=(-0.012, -0.006))
    for seed in range(5):
        p = grid_photo(4, 5, CONDITIONS["distortion"] if seed < 4 else pincushion, rng=seed)
        det = find_grid(p.image, 4, 5)
        assert det.found, det.reason
        h, w = p.image.shape[:2]
        kappa1_half_diag = p.camera.kappa1_per_mm2 * (np.hypot(w, h) / 2.0 * p.camera.pixel_size_mm[0]) ** 2
        assert det.diagnostics.lens_kappa1 == pytest.approx(kappa1_half_diag, abs=0.015)
        e = np.linalg.norm(det.points_px[:, None] - p.points_px[None], axis=2).min(axis=1)
        err_axis_px = float(np.sqrt(np.mean(e**2) / 2.0))
        # read through that lens, the dots' error is their noise's: 0.005-0.022 px per axis (read
        # through their blocks' homographies alone: 0.037-0.077 px, a smooth error no neighbour
        # shows, and the stated noise 0.22-0.29 x it)
        assert err_axis_px < 0.03 and 0.4 * err_axis_px < det.diagnostics.noise_px < 2.5 * err_axis_px
        assert det.diagnostics.noise_px < 0.03
        assert not det.doubtful.any()
    for name in ("clean", "noise"):
        det = find_grid(grid_photo(4, 5, CONDITIONS[name], rng=3).image, 4, 5)
        assert det.found and det.diagnostics.lens_kappa1 is None


@pytest.mark.parametrize("n_hidden,seed", [(2, 0), (3, 3), (3, 7), (3, 8)])
def test_partly_hidden_dots_through_a_wide_lens_are_each_flagged_with_a_std_that_covers_it(n_hidden, seed):
    """Dots partly hidden (15-25 % of each) in a 4 x 4 / 4 x 5 grid through a barrel lens: the
    lens's bend of the blocks (up to 1.5 px) and the misfits' bend of their neighbours hide each
    other, so hidden dots 2-5 px off passed at a noise of 0.4-0.8 px, or the grid was refused
    (3, 7). The misfits are sought through the lens the dots suggest and the lens again without
    them (core.detect.verify._lens_behind_misfits): each hidden dot is flagged with a std that
    covers its error, no other is, and they keep the dots' own noise."""
    rng = np.random.default_rng([91, seed, n_hidden])
    rows, cols = 4, int(rng.integers(4, 6))
    p = grid_photo(rows, cols, CONDITIONS["distortion"], rng=20_000 + seed)
    hidden = rng.choice(rows * cols, n_hidden, replace=False)
    img = p.image
    for k in hidden:
        img = cover_part_of_dot(img, p.dot_corners_px[k], float(rng.uniform(0.15, 0.25)), edge=int(rng.integers(4)))
    det = find_grid(img, rows, cols)
    assert det.found, det.reason
    d = np.linalg.norm(det.points_px[:, None] - p.points_px[None], axis=2)
    e, is_hidden = d.min(axis=1), np.isin(d.argmin(axis=1), hidden)
    assert np.array_equal(det.doubtful, is_hidden)
    assert np.all(e[is_hidden] <= 1.1 * det.sigma_px[is_hidden]), (e[is_hidden], det.sigma_px[is_hidden])
    assert det.diagnostics.lens_kappa1 is not None and np.all(det.sigma_px[~is_hidden] < 0.05)


def test_large_dots_through_a_wide_lens_are_read_through_it():
    """Dots 90 px wide through a barrel lens that bends the half-diagonal by a quarter (a hand-held
    close-up: 960 x 540, f 700 px, principal point off-centre): a dot's image is not its block's
    homography image of the dot, so its rectified centroid lay 0.3-0.6 px towards the image centre
    (RMS 0.32-0.35 px, while the photo's noise moves a centre by ~0.02 px) and a solve from such
    dots put the camera several stated stds too far. The finder reads the dots again through the
    lens it finds (``diagnostics.lens_kappa1``): within 0.1 px of the truth."""
    from domino_grid.core.sim.synthetic.images import degrade_image
    from domino_grid.core.sim.synthetic.rigs import Lens, hand_held_views, sheet_grid
    from domino_grid.core.target import DominoTarget

    W, H = 960, 540
    lens = Lens(
        f_mm=700 * 0.005,
        kappa1_per_mm2=0.032,
        kappa2_per_mm4=0.0,
        principal_point_px=((W - 1) / 2 + 22.5, (H - 1) / 2 - 20),
        pixel_size_mm=(0.005, 0.005),
        image_size_wh=(W, H),
    )
    views = hand_held_views(
        7, n_photos=3, lens=lens, sigma_px=0.0, distance_m=(0.22, 0.4), elevation_deg=(40, 75), margin_px=15
    )
    target = DominoTarget(tile_length_m=0.12, tile_width_m=0.12, dot_size_m=0.03, dot_polarity="dark")
    boards, dots, _ = dotted_grid_scene(sheet_grid(), target, sheet_margins=(0.9, 0.9, 0.9, 0.9))
    scene = FloorScene(
        dots_m=dots, boards_m=boards, dot_level=0.05, board_level=0.85, floor_level=0.3, floor_contrast=0.3
    )
    for k, view in enumerate(views.photos):
        img = render_floor(view.camera_in_frame, scene, rng=k, supersample=4)
        img = degrade_image(img, rng=100 + k, blur_sigma_px=0.8, noise_sigma=0.01)
        g = find_grid(img, 4, 3, options=GridFinderOptions(target=target))
        assert g.found, (k, g.reason)
        assert g.diagnostics.lens_kappa1 is not None and 0.2 < g.diagnostics.lens_kappa1 < 0.3
        err = np.min(np.linalg.norm(g.points_px[:, None] - view.points_px_true[None], axis=2), axis=1)
        assert np.sqrt(np.mean(err**2)) < 0.06 and err.max() < 0.1, (k, err)
