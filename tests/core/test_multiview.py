"""Pedersini's multi-view modes in the joint solver: one camera many photos (MVSC), fixed cameras,
hand-held boards (MVMC), the second radial term, the board gauge.

Synthetic ground truth from core.sim.synthetic.rigs; tolerances from the injected noise (the
solver's own stated std, checked against the truth) or float precision for noise-free data.
"""

import dataclasses

import numpy as np
import pytest

from domino_grid.core.calib.network.model import _GROUP_SIZE, _POSE_SIZE
from domino_grid.core.calib.network_solver import (
    NetworkOptions,
    NetworkPhoto,
    NetworkProblem,
    _gauge_anchors,
    _Model,
    solve_network,
)
from domino_grid.core.calib.observations import build_observations
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar
from domino_grid.core.errors import InputError
from domino_grid.core.geometry.transforms import matrix_to_rotvec
from domino_grid.core.sim.synthetic import BUMBLEBEE_LIKE, SONY_LIKE, Lens, hand_held_views, stereo_rig_views

_LOOSE = TsaiOptions(check_outliers=False, max_rms_px=50.0, max_rel_std_f=10.0)


def _photos(truth, *, exact=False, lens_model="kappa1", boards=True, fixed=True, camera_id=True, fit_pp=True):
    out = []
    for ph in truth.photos:
        uv = ph.points_px_true if exact else ph.points_px
        r = calibrate_coplanar(
            ph.grid.points_world_m(),
            uv,
            image_size_wh=ph.camera_true.image_size_wh,
            pixel_size_mm=ph.camera_true.pixel_size_mm,
            options=_LOOSE,
        )
        out.append(
            NetworkPhoto(
                name=ph.name,
                initial_camera=r.camera,
                points_px=uv,
                grid=ph.grid,
                camera_id=ph.camera_id if camera_id else None,
                fixed_pose=ph.fixed_pose and fixed,
                board_pose=ph.board_pose if boards else None,
                lens_model=lens_model,
                fit_principal_point=fit_pp,
            )
        )
    return tuple(out)


def _rot_deg(Ra, Rb):
    return float(np.degrees(np.linalg.norm(matrix_to_rotvec(Ra.T @ Rb))))


K1_LENS = Lens(3.915, 0.0241, 0.0, (315.1, 246.4))


def test_rig_jacobian_with_boards_and_shared_poses_matches_finite_differences():
    truth = stereo_rig_views(3, n_poses=3)
    prob = NetworkProblem(photos=_photos(truth, lens_model="kappa1_kappa2"))
    obs = build_observations(prob.photos, prob.placements, prob.target)
    anchors, _ = _gauge_anchors(prob, obs, [])
    m = _Model(prob, obs, [], NetworkOptions(), 0.1, anchors)
    assert m.NP == 2 and m.B == 3 and m.G == 2
    rng = np.random.default_rng(0)
    x = m.initial_x()
    x[m.off_p : m.off_l] += rng.normal(0, 0.05, m.off_l - m.off_p)
    x[m.off_b :] += rng.normal(0, 0.05, x.size - m.off_b)
    x[4 : m.off_p : _GROUP_SIZE] = 5e-4  # kappa2
    J = m.jacobian(x).toarray()
    Jn = np.zeros_like(J)
    for c in range(x.size):
        h = 1e-6 * max(1.0, abs(x[c]))
        xp, xm = x.copy(), x.copy()
        xp[c] += h
        xm[c] -= h
        Jn[:, c] = (m.residuals(xp) - m.residuals(xm)) / (2 * h)
    assert np.max(np.abs(J - Jn)) < 1e-6 * np.max(np.abs(J))


@pytest.mark.parametrize("lens_model", ["kappa1", "kappa1_kappa2"])
def test_stereo_rig_noise_free_is_recovered_exactly(lens_model):
    lens = K1_LENS if lens_model == "kappa1" else BUMBLEBEE_LIKE
    truth = stereo_rig_views(5, n_poses=5, lenses=(lens, lens), sigma_px=0.0)
    # the smallest dot sigma a survey may state (core.io.limits.SIGMA_PX_MIN): below it the float
    # round-off of the projection (the two-term distortion inversion) reaches the convergence
    # test's 1e-6 chi^2 and the solve rightly says it could not tell it had converged
    res = solve_network(
        NetworkProblem(photos=_photos(truth, exact=True, lens_model=lens_model)), NetworkOptions(sigma_px=1e-3)
    )
    assert res.gauge_boards == ("pair01",) and not res.warnings
    for cam, ph in zip(res.cameras, truth.photos):
        np.testing.assert_allclose(cam.position_m, ph.camera_true.position_m, atol=1e-7)
        assert abs(cam.f_mm - ph.camera_true.f_mm) < 1e-7
        assert abs(cam.kappa1_per_mm2 - ph.camera_true.kappa1_per_mm2) < 1e-7
        assert abs(cam.kappa2_per_mm4 - ph.camera_true.kappa2_per_mm4) < 1e-7
    for bp in res.board_poses:
        R, t = truth.board_poses[bp.id]
        np.testing.assert_allclose(bp.t_world_board_m, t, atol=1e-8)
        assert _rot_deg(bp.R_world_board, R) < 1e-6
    # every photo of a fixed camera has the same pose
    left = [c for c, n in zip(res.cameras, res.photo_names) if n.startswith("left")]
    assert all(np.array_equal(c.t_cam_world_m, left[0].t_cam_world_m) for c in left)


def test_stereo_rig_with_noise_agrees_with_its_stated_std():
    """Baseline, f and board poses within 4 of the solver's own std of the truth (0.1 px noise)."""
    truth = stereo_rig_views(7, n_poses=6, lenses=(K1_LENS, K1_LENS), sigma_px=0.1)
    res = solve_network(NetworkProblem(photos=_photos(truth)), NetworkOptions())
    cov = res.covariance
    assert 0.07 < res.sigma_px < 0.13
    for j, (cam, ph) in enumerate(zip(res.cameras, truth.photos)):
        assert abs(cam.f_mm - ph.camera_true.f_mm) < 4 * cov.f_std_mm[j]
        assert np.all(np.abs(cam.position_m - ph.camera_true.position_m) < 4 * cov.camera_centre_std_m[j] + 1e-9)
    assert cov.board_cov.shape == (6, 6, 6) and np.all(cov.board_cov[0] == 0)  # the gauge board
    for b, bp in enumerate(res.board_poses[1:], start=1):
        _, t = truth.board_poses[bp.id]
        std_t = np.sqrt(np.diag(cov.board_cov[b])[3:])
        assert np.all(np.abs(bp.t_world_board_m - t) < 4 * std_t)


def test_one_camera_many_photos_is_one_camera():
    """MVSC: photos sharing a camera_id get one set of intrinsics, within 4 std of the truth."""
    truth = hand_held_views(2, n_photos=10, lens=SONY_LIKE, sigma_px=0.1)
    res = solve_network(NetworkProblem(photos=_photos(truth, lens_model="kappa1_kappa2")), NetworkOptions())
    f = {c.f_mm for c in res.cameras}
    assert len(f) == 1
    std = res.covariance.f_std_mm[0]
    assert abs(res.cameras[0].f_mm - SONY_LIKE.f_mm) < 4 * std
    k2_std = np.sqrt(res.covariance.intrinsics_cov[0, 4, 4])
    assert k2_std > 0 and abs(res.cameras[0].kappa2_per_mm4 - SONY_LIKE.kappa2_per_mm4) < 4 * k2_std


def test_static_sheet_and_moved_board_give_the_same_intrinsics():
    """The same images as a hand-held camera over a static sheet, or a fixed camera and a board
    moved by hand (every photo its own board_pose): the same optimum."""
    sheet = hand_held_views(4, n_photos=8, sigma_px=0.1)
    boards = hand_held_views(4, n_photos=8, sigma_px=0.1, boards=True)
    a = solve_network(NetworkProblem(photos=_photos(sheet)), NetworkOptions())
    b = solve_network(NetworkProblem(photos=_photos(boards)), NetworkOptions())
    assert b.gauge_boards == ("board01",) and not b.warnings
    ca, cb = a.cameras[0], b.cameras[0]
    assert abs(ca.f_mm - cb.f_mm) < 1e-6 * ca.f_mm
    assert abs(ca.kappa1_per_mm2 - cb.kappa1_per_mm2) < 1e-6 * abs(ca.kappa1_per_mm2)
    np.testing.assert_allclose(a.covariance.f_std_mm[0], b.covariance.f_std_mm[0], rtol=1e-3)
    assert abs(a.rms_px_total - b.rms_px_total) < 1e-9


def test_boards_tied_to_nothing_are_held_and_named():
    """A hand-held camera moving a board per photo: every photo is its own group, held at its board."""
    truth = hand_held_views(6, n_photos=4, sigma_px=0.1, boards=True)
    res = solve_network(NetworkProblem(photos=_photos(truth, fixed=False)), NetworkOptions())
    assert res.gauge_boards == ("board01", "board02", "board03", "board04")
    assert len(res.warnings) == 3 and "board02" in res.warnings[0] and "tied to nothing" in res.warnings[0]
    f = {c.f_mm for c in res.cameras}
    assert len(f) == 1  # still one camera


def test_fixed_pose_must_agree_on_every_photo_of_a_camera():
    truth = stereo_rig_views(8, n_poses=2)
    photos = list(_photos(truth))
    photos[1] = dataclasses.replace(photos[1], fixed_pose=False)
    with pytest.raises(InputError, match="fixed_pose"):
        solve_network(NetworkProblem(photos=tuple(photos)))


def test_pose_blocks_shared_by_a_fixed_camera():
    truth = stereo_rig_views(9, n_poses=4)
    prob = NetworkProblem(photos=_photos(truth))
    obs = build_observations(prob.photos, (), prob.target)
    m = _Model(prob, obs, [], NetworkOptions(), 0.1, [])
    assert m.n_full == 2 * _GROUP_SIZE + 2 * _POSE_SIZE + 4 * _POSE_SIZE
    free_boards = m.free_self[m.off_b :].reshape(4, _POSE_SIZE)
    assert not free_boards[0].any() and free_boards[1:].all()
