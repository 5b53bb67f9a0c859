"""The network covariance's banded selected inverse (core.calib.network.covariance): below
``_DENSE_LIMIT`` rows the solver inverts densely, so the block-tridiagonal recursion that large
networks use is checked here directly, against a dense inverse, on its own and inside the solver."""

import numpy as np
import pytest
import scipy.sparse as sp

from domino_grid.core.calib.network.covariance import _DENSE_LIMIT, _block_tridiagonal_selected_inverse, _covariance
from domino_grid.core.calib.network.gauge import _gauge_anchors
from domino_grid.core.calib.network.model import _Model
from domino_grid.core.calib.network_solver import NetworkOptions
from domino_grid.core.calib.observations import build_observations
from domino_grid.core.calib.tsai import TsaiOptions, calibrate_coplanar
from domino_grid.core.errors import CalibrationError
from domino_grid.core.sim.synthetic import simulated_site


def _chain_spd(n_blocks, block, rng, loop=False):
    """SPD matrix of a chain of ``n_blocks`` dense blocks coupled to their neighbours (a leapfrog
    chain's reduced placement system), rows shuffled so the reordering has work to do."""
    n = n_blocks * block
    A = np.zeros((n, n))
    pairs = [(i, i + 1) for i in range(n_blocks - 1)] + ([(n_blocks - 1, 0)] if loop else [])
    for i in range(n_blocks):
        G = rng.normal(size=(block, block))
        A[i * block : (i + 1) * block, i * block : (i + 1) * block] += G @ G.T + block * np.eye(block)
    for i, j in pairs:
        B = 0.5 * rng.normal(size=(block, block))
        A[i * block : (i + 1) * block, j * block : (j + 1) * block] += B
        A[j * block : (j + 1) * block, i * block : (i + 1) * block] += B.T
    perm = rng.permutation(n)
    where = np.argsort(perm)  # row of the shuffled matrix that holds original row k
    return sp.csr_matrix(A[np.ix_(perm, perm)]), where


@pytest.mark.parametrize("loop", [False, True])
def test_banded_selected_inverse_matches_the_dense_inverse_on_the_pattern(loop):
    rng = np.random.default_rng(1)
    S, where = _chain_spd(70, 3, rng, loop=loop)
    Z = np.linalg.inv(S.toarray())
    get = _block_tridiagonal_selected_inverse(S, dense_limit=0)  # force the banded recursion
    r, c = S.nonzero()  # every entry the solver asks for lies in S's pattern
    got = np.array([get([i], [j])[0, 0] for i, j in zip(r, c)])
    np.testing.assert_allclose(got, Z[r, c], rtol=0, atol=1e-10 * np.abs(Z).max())
    # block requests (what _covariance makes): a placement's own block and its neighbour's
    b0, b1 = where[0:3], where[3:6]
    np.testing.assert_allclose(get(b0, np.r_[b0, b1]), Z[np.ix_(b0, np.r_[b0, b1])], atol=1e-10 * np.abs(Z).max())
    # the default limit inverts this size densely: the same numbers, every entry available
    dense = _block_tridiagonal_selected_inverse(S)
    assert S.shape[0] <= _DENSE_LIMIT
    np.testing.assert_allclose(dense(np.arange(10), np.arange(200, 210)), Z[:10, 200:210], atol=1e-12 * np.abs(Z).max())


def test_banded_selected_inverse_refuses_entries_outside_the_band():
    S, where = _chain_spd(60, 2, np.random.default_rng(2))
    get = _block_tridiagonal_selected_inverse(S, dense_limit=0)
    get(where[[0, 1]], where[[2, 3]])  # neighbouring blocks: inside the band
    with pytest.raises(CalibrationError, match="outside the band"):
        get(where[[0]], where[[119]])  # the two ends of the open chain: far outside it


def test_network_covariance_is_the_same_through_the_banded_path():
    net = simulated_site(12, seed=5, n_surveyed=2, close_loop=True, sigma_px=0.15)
    cams = [
        calibrate_coplanar(
            net.nominal_world_points(j),
            ph.points_px,
            image_size_wh=ph.camera_true.image_size_wh,
            pixel_size_mm=ph.camera_true.pixel_size_mm,
            options=TsaiOptions(focal_length_mm=ph.focal_length_mm),
        ).camera
        for j, ph in enumerate(net.photos)
    ]
    prob = net.problem(cams)
    obs = build_observations(prob.photos, prob.placements, prob.target)
    placements = list(prob.placements)
    anchors, _ = _gauge_anchors(prob, obs, placements)
    model = _Model(prob, obs, placements, NetworkOptions(sigma_px=0.15), 0.15, anchors)
    x = model.initial_x()  # the covariance formula at the per-camera Tsai start (any point will do)
    assert int(model.free_self[model.off_l :].sum()) > 60  # a real reduced placement system
    dense, cross_d, _ = _covariance(model, x, model.free_self)
    banded, cross_b, _ = _covariance(model, x, model.free_self, dense_limit=0)
    for name in ("camera_cov", "pose_cov", "intrinsics_cov", "camera_centre_cov_m2", "placement_cov"):
        a, b = getattr(dense, name), getattr(banded, name)
        np.testing.assert_allclose(b, a, rtol=1e-8, atol=1e-12 * np.abs(a).max(), err_msg=name)
    # cross-covariances of adjoining placements (the loop closures use them)
    for i, p in enumerate(placements):
        for a in p.adjoins:
            j = [q.id for q in placements].index(a)
            np.testing.assert_allclose(cross_b(i, j), cross_d(i, j), rtol=1e-8, atol=1e-14)
